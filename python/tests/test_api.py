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


@pytest.mark.parametrize(
    "extra",
    [[], ["--units", "mm"], ["--scale", "0.5", "--up", "0,0,1"], ["--no-area"]],
)
def test_measure_equals_cli(plant_files, cli, tmp_path, untimed, extra):
    f = plant_files["maize"]
    cli("-q", "measure", f, "--out", tmp_path, *extra)
    want = json.loads((tmp_path / "traits.json").read_text())
    kw = {}
    if "--units" in extra:
        kw["units"] = "mm"
    if "--scale" in extra:
        kw["scale"] = 0.5
        kw["up"] = (0, 0, 1)
    if "--no-area" in extra:
        kw["area"] = False
    assert untimed(plantscan.measure_file(f, **kw)) == untimed(want)
    c = plantscan.read_cloud(f)
    got = plantscan.measure(c.points, c.colors, c.normals, **kw)
    assert untimed(got) == untimed(want)
    assert want["plant"]["leaf_count"] >= 1
    areas = [l["area"] for l in got["leaves"]]
    if kw.get("area", True):
        # Leaf areas are filled (most leaves get one), and they add up.
        assert sum(a is not None for a in areas) >= len(areas) - 1 >= 0
        assert got["plant"]["leaf_area"] == pytest.approx(
            sum(a for a in areas if a is not None), rel=1e-12
        )
    else:
        assert set(areas) == {None} and got["plant"]["leaf_area"] is None


def test_measure_area_scales_with_units(plant_files):
    f = plant_files["maize"]
    cm = plantscan.measure_file(f, units="cm")
    mm = plantscan.measure_file(f, units="mm")
    # Same cloud, declared in mm: areas are 0.1² of the cm ones.
    assert mm["plant"]["leaf_area"] == pytest.approx(0.01 * cm["plant"]["leaf_area"], rel=1e-9)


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
    got = plantscan.measure(a.points[:20000], a.colors[:20000], area=False)
    assert got["units"] == "model units"


def test_leaf_meshes_equal_cli_meshes(plant_files, cli, tmp_path):
    f = plant_files["tomato"]
    cli("-q", "measure", f, "--out", tmp_path, "--meshes")
    want = json.loads((tmp_path / "traits.json").read_text())
    ply = plantscan.read_mesh(tmp_path / "leaves.ply")
    assert ply.faces.dtype == np.uint32 and ply.faces.shape[1] == 3
    c = plantscan.read_cloud(f, non_finite="keep")
    seg = plantscan.segment(c.points, c.colors)
    leaves = plantscan.leaf_meshes(c, seg)
    assert [l["id"] for l in leaves] == [l["id"] for l in want["leaves"]]
    by_id = {l["id"]: l for l in want["leaves"]}
    base = 0
    for lm in leaves:
        assert lm["vertices"].dtype == np.float64 and lm["faces"].dtype == np.uint32
        assert lm["area"] == by_id[lm["id"]]["area"]
        # leaves.ply concatenates the leaf meshes in id order, with a per-face leaf id.
        sel = ply.face_properties["leaf"] == lm["id"]
        np.testing.assert_array_equal(ply.faces[sel] - base, lm["faces"])
        n = len(lm["vertices"])
        np.testing.assert_allclose(ply.vertices[base:base + n], lm["vertices"], rtol=1e-12)
        base += n
        if lm["area"] is None:
            assert lm["reason"] and len(lm["faces"]) == 0
        else:
            # The area is the sum of the mesh's triangle areas.
            v = lm["vertices"][lm["faces"].astype(np.int64)]
            tri = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
            assert tri.sum() == pytest.approx(lm["area"], rel=1e-9)
            assert lm["check"] is not None and lm["depth"] >= 2
    assert base == len(ply.vertices)
    assert sum(1 for l in leaves if l["area"] is not None) >= 1


def test_leaf_meshes_degenerate_leaf_has_a_reason():
    a = plantscan.synth("maize", seed=3, points=8000)
    # Truth labels for the real leaves, plus a leaf of 10 collinear points.
    line = np.column_stack([np.linspace(0, 1, 10), np.zeros(10), np.full(10, 5.0)])
    pts = np.vstack([a.points, line])
    leaf = np.concatenate([np.where(a.organ == 2, a.leaf, 0), np.full(10, 99)]).astype(np.uint32)
    out = {l["id"]: l for l in plantscan.leaf_meshes(pts, leaf, up=(0, 0, 1))}
    assert out[99]["area"] is None and "too few points" in out[99]["reason"]
    assert out[99]["faces"].shape == (0, 3) and out[99]["vertices"].shape == (0, 3)
    real = [l for i, l in out.items() if i != 99]
    assert len(real) == a.truth["leaf_count"]
    assert sum(l["area"] is not None for l in real) >= len(real) - 1
    # With fewer points allowed, the same leaf is refused for being a line.
    few = plantscan.leaf_meshes(line, np.full(10, 1, dtype=np.uint32), min_points=5)
    assert few[0]["area"] is None and "collinear" in few[0]["reason"]
    with pytest.raises(plantscan.OptionError, match="depth"):
        plantscan.leaf_meshes(line, np.ones(10, dtype=np.uint32), depth=42)
    with pytest.raises(plantscan.OptionError, match="up"):
        plantscan.leaf_meshes(line, np.ones(10, dtype=np.uint32), up=(0, 0, 0))
    with pytest.raises(plantscan.InputError, match="leaf has 3 values"):
        plantscan.leaf_meshes(line, np.ones(3, dtype=np.uint32))
