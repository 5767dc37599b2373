import json
import threading
import time

import numpy as np
import pytest

import plantscan


def test_version_and_names():
    assert plantscan.__version__.count(".") == 2
    assert "auto" in plantscan.METHODS and "euclidean" in plantscan.METHODS
    assert "maize" in plantscan.SPECIES


def test_synth_is_seeded_and_labelled():
    a = plantscan.synth("maize", seed=3, points=8000)
    b = plantscan.synth("maize", seed=3, points=8000)
    c = plantscan.synth("maize", seed=4, points=8000)
    assert a.points.dtype == np.float64 and a.points.shape[1] == 3
    assert a.colors.dtype == np.float32 and a.colors.shape == a.points.shape
    assert len(a.organ) == len(a) == len(a.leaf)
    np.testing.assert_array_equal(a.points, b.points)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)
    # Truth labels agree with truth.json.
    ids = set(np.unique(a.leaf[a.organ == 2]).tolist())
    assert len(ids) == a.truth["leaf_count"]


def test_arrays_out_of_rust_are_not_copies():
    a = plantscan.synth("tomato", seed=1, points=5000)
    # numpy owns no data: the buffer is the Rust Vec, held by a base object.
    assert not a.points.flags["OWNDATA"] and a.points.base is not None
    assert a.points.flags["C_CONTIGUOUS"]


def test_write_read_round_trip(tmp_path):
    a = plantscan.synth("chilli", seed=2, points=5000)
    f = tmp_path / "c.ply"
    plantscan.write_cloud(f, a.points, a.colors, properties={"organ": a.organ.astype(np.int32)})
    r = plantscan.read_cloud(f)
    np.testing.assert_array_equal(r.points, a.points)
    assert np.abs(r.colors - a.colors).max() <= 0.5 / 255 + 1e-6
    np.testing.assert_array_equal(r.properties["organ"], a.organ.astype(np.int32))
    assert r.info["format"].lower().startswith("ply")
    assert "Cloud(5" in repr(r) or len(r) == len(a)


def test_read_cloud_matches_cli_info(plant_files, cli):
    f = plant_files["maize"]
    info = json.loads(cli("--json", "info", f).stdout)
    c = plantscan.read_cloud(f)
    assert len(c) == info["points"]


def test_clean_keeps_a_subset():
    a = plantscan.synth("maize", seed=3, points=10000, outliers=0.02)
    kept, cloud, report = plantscan.clean(a.points, a.colors)
    assert len(kept) == len(cloud) < len(a)
    np.testing.assert_array_equal(cloud.points, a.points[kept.astype(np.int64)])
    # Ground points (organ 0) are mostly removed, plant points mostly kept.
    organ = a.organ[kept.astype(np.int64)]
    assert (organ == 0).sum() < 0.1 * (a.organ == 0).sum()
    assert (organ == 2).sum() > 0.9 * (a.organ == 2).sum()
    assert report["ground"] is not None


def test_segment_matches_cli_segmentation_json(plant_files, cli, tmp_path):
    f = plant_files["tomato"]
    cli("-q", "segment", f, "--out", tmp_path)
    doc = json.loads((tmp_path / "segmentation.json").read_text())
    c = plantscan.read_cloud(f)
    organ, leaf, info = plantscan.segment(c.points, c.colors)
    assert set(info) == set(doc)
    for k in ("points", "leaf_count", "leaves", "parameters", "method", "options", "up"):
        assert info[k] == doc[k], k
    seg = plantscan.read_cloud(tmp_path / "segmented.ply")
    np.testing.assert_array_equal(organ, seg.properties["organ"])
    np.testing.assert_array_equal(leaf, seg.properties["leaf"])
    assert len(np.unique(leaf[leaf > 0])) == info["leaf_count"]


def test_segment_methods_and_options():
    a = plantscan.synth("maize", seed=3, points=8000)
    s = plantscan.segment(a.points, a.colors, method="euclidean", radius=0.6, min_points=5)
    assert s.info["method"] == "euclidean"
    assert s.info["parameters"]["radius"] == pytest.approx(0.6)
    with pytest.raises(plantscan.OptionError, match="radius"):
        plantscan.segment(a.points, method="auto", radius=0.5)
    with pytest.raises(plantscan.OptionError, match="method"):
        plantscan.segment(a.points, method="nope")


@pytest.mark.parametrize("extra", [[], ["--units", "mm"], ["--scale", "0.5", "--up", "0,0,1"]])
def test_measure_equals_cli(plant_files, cli, tmp_path, untimed, extra):
    f = plant_files["maize"]
    # Leaf areas (screened Poisson) are not in the Python module yet.
    cli("-q", "measure", f, "--out", tmp_path, "--no-area", *extra)
    want = json.loads((tmp_path / "traits.json").read_text())
    kw = {}
    if "--units" in extra:
        kw["units"] = "mm"
    if "--scale" in extra:
        kw["scale"] = 0.5
        kw["up"] = (0, 0, 1)
    assert untimed(plantscan.measure_file(f, **kw)) == untimed(want)
    c = plantscan.read_cloud(f)
    got = plantscan.measure(c.points, c.colors, c.normals, **kw)
    assert untimed(got) == untimed(want)
    assert want["plant"]["leaf_count"] >= 1


def test_errors_carry_the_core_message(tmp_path):
    missing = tmp_path / "nope.ply"
    with pytest.raises(plantscan.InputError, match="nope.ply"):
        plantscan.read_cloud(missing)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat nonsense\n")
    with pytest.raises(plantscan.InputError, match="bad.ply"):
        plantscan.measure_file(bad)
    with pytest.raises(plantscan.InputError, match="empty"):
        plantscan.segment(np.zeros((0, 3)))
    with pytest.raises(plantscan.InputError, match="same location"):
        plantscan.segment(np.ones((10, 3)))
    with pytest.raises(plantscan.InputError, match="finite"):
        plantscan.segment(np.full((10, 3), np.nan))
    with pytest.raises(plantscan.InputError, match="shape"):
        plantscan.segment(np.zeros((10, 2)))
    a = plantscan.synth("maize", seed=1, points=3000)
    with pytest.raises(plantscan.OptionError, match="scale"):
        plantscan.measure(a.points, scale=-1.0)
    with pytest.raises(plantscan.OptionError, match="units"):
        plantscan.measure(a.points, units="inch")
    with pytest.raises(plantscan.OptionError, match="species|unknown"):
        plantscan.synth("banana")
    with pytest.raises(plantscan.OptionError, match="stage"):
        plantscan.synth("maize", stage=2.0)
    for e in (plantscan.InputError, plantscan.OptionError, plantscan.OutputError,
              plantscan.InternalError):
        assert issubclass(e, plantscan.PlantscanError)


def test_long_calls_release_the_gil():
    a = plantscan.synth("maize", seed=3, points=60000)
    done = threading.Event()
    ticks = 0

    def work():
        plantscan.measure(a.points, a.colors)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.005)
    t.join()
    # With the GIL held for the whole call this loop could not run meanwhile.
    assert ticks > 20


def test_keyboard_interrupt_propagates_and_module_still_works():
    import _thread

    a = plantscan.synth("maize", seed=3, points=60000)
    timer = threading.Timer(0.05, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        plantscan.measure(a.points, a.colors)
        time.sleep(10)  # reached only if the call ignored Ctrl-C and finished first
    timer.cancel()
    assert plantscan.measure(a.points[:20000], a.colors[:20000])["units"] == "model units"
