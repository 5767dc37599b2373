"""plantscan's MeshLab filters inside the real pymeshlab 2025.7.post1 runtime.

Each filter runs on synthetic plants; labels and values must equal the
CLI's (`plantscan segment` / `plantscan measure` on the same file), and bad
input must raise a Python exception without killing the session.
"""

import math

import numpy as np
import pymeshlab
import pytest

from conftest import run_cli  # noqa: F401  (documents where the references come from)


def read_ply_props(path, names):
    """Vertex properties of a binary little-endian PLY written by plantscan."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    types = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
             "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
             "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
             "float32": "f4", "float64": "f8"}
    assert "format binary_little_endian 1.0" in header
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = [h.split() for h in header if h.startswith("property")]
    dtype = np.dtype([(p[2], "<" + types[p[1]]) for p in props])
    arr = np.frombuffer(data, dtype=dtype, count=n, offset=end)
    return {k: np.array(arr[k]) for k in names}


def same(a, b):
    """Equal, NaN equal to NaN (a missing value on both sides)."""
    if a is None or (isinstance(a, float) and math.isnan(a)):
        return b is None or (isinstance(b, float) and math.isnan(b))
    return a == b


def test_filters_are_registered(ms):
    names = set(pymeshlab.filter_list())
    for f in ["compute_plant_cleaning", "compute_plant_segmentation", "compute_plant_traits"]:
        assert f in names


@pytest.mark.parametrize("species", ["tomato", "maize"])
def test_segmentation_writes_the_cli_labels(ms, plants, species):
    p = plants[species]
    ms.load_new_mesh(str(p["ply"]))
    n = ms.current_mesh().vertex_number()
    out = ms.apply_filter("compute_plant_segmentation")
    m = ms.current_mesh()
    organ = m.vertex_custom_scalar_attribute_array("organ")
    leaf = m.vertex_custom_scalar_attribute_array("leaf")
    ref = read_ply_props(p["segmented"], ["organ", "leaf", "red", "green", "blue"])
    assert organ.shape == (n,) and len(ref["organ"]) == n
    np.testing.assert_array_equal(organ.astype(np.int64), ref["organ"])
    np.testing.assert_array_equal(leaf.astype(np.int64), ref["leaf"])
    # quality = leaf id, colour by leaf (the CLI's display colours)
    np.testing.assert_array_equal(m.vertex_scalar_array().astype(np.int64), ref["leaf"])
    rgb = np.round(m.vertex_color_matrix()[:, :3] * 255).astype(np.int64)
    np.testing.assert_array_equal(rgb, np.stack([ref["red"], ref["green"], ref["blue"]], 1))
    seg = p["segmentation"]
    assert out["leaf_count"] == seg["leaf_count"] >= 2
    assert out["stem_points"] == seg["points"]["stem"]
    assert out["leaf_points"] == seg["points"]["leaf"]
    assert out["unlabelled_points"] == n - seg["points"]["stem"] - seg["points"]["leaf"]
    assert math.isnan(out["radius"])  # auto has no radius


def test_euclidean_returns_its_chosen_radius(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    out = ms.apply_filter("compute_plant_segmentation", method="euclidean")
    assert out["radius"] > 0 and math.isfinite(out["radius"])
    fixed = ms.apply_filter("compute_plant_segmentation", method="euclidean", radius=0.6)
    assert fixed["radius"] == pytest.approx(0.6)


@pytest.mark.parametrize("species", ["tomato", "maize"])
def test_traits_equal_plantscan_measure(ms, plants, species):
    p = plants[species]
    ms.load_new_mesh(str(p["ply"]))
    before = ms.current_mesh().vertex_matrix().copy()
    out = ms.apply_filter("compute_plant_traits", scale=1.0)
    t = p["traits"]
    assert out["leaf_count"] == t["plant"]["leaf_count"] >= 2
    assert same(out["stem_height"], t["plant"]["stem_height"])
    assert same(out["plant_height"], t["plant"]["plant_height"])
    ids = [int(i) for i in out["leaf_ids"]]
    assert ids == [leaf["id"] for leaf in t["leaves"]]
    for key in ["length", "width", "area"]:
        got = [float(v) for v in out["leaf_" + key]]
        want = [leaf[key] for leaf in t["leaves"]]
        assert all(same(g, w) for g, w in zip(got, want)), (key, got, want)
    # measuring does not change the layer
    np.testing.assert_array_equal(ms.current_mesh().vertex_matrix(), before)


def test_traits_scale_multiplies_lengths(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    units = ms.apply_filter("compute_plant_traits")
    cm = ms.apply_filter("compute_plant_traits", scale=10.0)
    assert cm["plant_height"] == pytest.approx(10.0 * units["plant_height"], rel=1e-9)


def test_cleaning_adds_the_plant_as_a_layer(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    n = ms.current_mesh().vertex_number()
    out = ms.apply_filter("compute_plant_cleaning")
    assert ms.mesh_number() == 2
    kept = ms.current_mesh().vertex_number()
    assert out["kept_points"] == kept
    assert out["removed_points"] == n - kept > 0  # the synthetic ground is removed
    assert out["ground_found"]
    ms.set_current_mesh(0)
    assert ms.current_mesh().vertex_number() == n  # input layer unchanged


def test_cleaning_voxel_size_down_samples(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    full = ms.apply_filter("compute_plant_cleaning")["kept_points"]
    ms.set_current_mesh(0)
    coarse = ms.apply_filter("compute_plant_cleaning", voxel_size=1.0)["kept_points"]
    assert 0 < coarse < full


def add_empty_layer(ms, tmp_path):
    """pymeshlab cannot build an empty Mesh; a PLY with no vertices loads as one."""
    p = tmp_path / "empty.ply"
    p.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                 "property float y\nproperty float z\nend_header\n")
    ms.load_new_mesh(str(p))
    assert ms.current_mesh().vertex_number() == 0


def bad_layers():
    nan = np.full((50, 3), np.nan)
    return {
        "all_nan": pymeshlab.Mesh(vertex_matrix=nan),
        "one_point": pymeshlab.Mesh(vertex_matrix=np.zeros((1, 3))),
        "identical": pymeshlab.Mesh(vertex_matrix=np.ones((200, 3))),
    }


@pytest.mark.parametrize("case", ["empty", "all_nan", "one_point", "identical"])
@pytest.mark.parametrize(
    "filt", ["compute_plant_cleaning", "compute_plant_segmentation", "compute_plant_traits"]
)
def test_bad_clouds_raise_and_the_session_survives(ms, plants, tmp_path, case, filt):
    if case == "empty":
        add_empty_layer(ms, tmp_path)
    else:
        ms.add_mesh(bad_layers()[case])
    with pytest.raises(pymeshlab.PyMeshLabException) as e:
        ms.apply_filter(filt)
    assert "plantscan" in str(e.value)
    # the session still works: a good plant afterwards
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    assert ms.apply_filter("compute_plant_segmentation")["leaf_count"] >= 2


def test_bad_parameters_raise(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    with pytest.raises(pymeshlab.PyMeshLabException, match="radius"):
        ms.apply_filter("compute_plant_segmentation", radius=0.5)  # auto takes no radius
    with pytest.raises(pymeshlab.PyMeshLabException, match="scale"):
        ms.apply_filter("compute_plant_traits", scale=-1.0)
    with pytest.raises(pymeshlab.PyMeshLabException, match="voxel_size"):
        ms.apply_filter("compute_plant_cleaning", voxel_size=-2.0)


def test_a_plant_with_nan_rows_keeps_them_unlabelled(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    v = ms.current_mesh().vertex_matrix().copy()
    v[::97] = np.nan
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v))
    out = ms.apply_filter("compute_plant_segmentation")
    organ = ms.current_mesh().vertex_custom_scalar_attribute_array("organ")
    assert (organ[::97] == 0).all()
    assert out["leaf_count"] >= 2


def test_two_million_points_do_not_crash(ms):
    rng = np.random.default_rng(7)
    n = 2_000_000
    # a noisy vertical cylinder (a "stem") over a ground plane
    t = rng.uniform(0, 2 * np.pi, n // 2)
    stem = np.stack([0.5 * np.cos(t), 0.5 * np.sin(t), rng.uniform(0, 30, n // 2)], 1)
    ground = np.stack(
        [rng.uniform(-20, 20, n // 2), rng.uniform(-20, 20, n // 2), rng.normal(0, 0.01, n // 2)], 1
    )
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.concatenate([stem, ground])))
    try:
        out = ms.apply_filter("compute_plant_cleaning", voxel_size=0.5)
        assert out["kept_points"] > 0
    except pymeshlab.PyMeshLabException as e:  # a clear refusal is fine, a crash is not
        assert "plantscan" in str(e)
    assert ms.current_mesh().vertex_number() > 0
