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


TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
         "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
         "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
         "float32": "f4", "float64": "f8"}


def _header(data):
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    assert "format binary_little_endian 1.0" in header
    return end, header


def read_ply_props(path, names):
    """Vertex properties of a binary little-endian PLY written by plantscan."""
    data = path.read_bytes()
    end, header = _header(data)
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = [h.split() for h in header if h.startswith("property")]
    dtype = np.dtype([(p[2], "<" + TYPES[p[1]]) for p in props])
    arr = np.frombuffer(data, dtype=dtype, count=n, offset=end)
    return {k: np.array(arr[k]) for k in names}


def read_leaf_meshes(path):
    """leaves.ply of `plantscan measure --meshes` (binary LE: vertex x y z,
    then faces as a uchar-counted int list followed by an int `leaf`):
    {leaf id: (face count, area)}."""
    data = path.read_bytes()
    end, header = _header(data)
    elems, cur = [], None
    for h in header:
        w = h.split()
        if w[0] == "element":
            cur = (w[1], int(w[2]), [])
            elems.append(cur)
        elif w[0] == "property":
            cur[2].append(w[1:])
    (vname, nv, vprops), (fname, nf, fprops) = elems
    assert vname == "vertex" and fname == "face", header
    vdt = np.dtype([(p[-1], "<" + TYPES[p[0]]) for p in vprops])
    verts = np.frombuffer(data, dtype=vdt, count=nv, offset=end)
    xyz = np.stack([verts["x"], verts["y"], verts["z"]], 1).astype(np.float64)
    assert fprops[0][:3] == ["list", "uchar", fprops[0][2]] and fprops[0][3] == "vertex_indices"
    assert [p[-1] for p in fprops[1:]] == ["leaf"], fprops
    idx_t, leaf_t = "<" + TYPES[fprops[0][2]], "<" + TYPES[fprops[1][0]]
    fdt = np.dtype([("n", "u1"), ("v", idx_t, 3), ("leaf", leaf_t)])
    faces = np.frombuffer(data, dtype=fdt, count=nf, offset=end + nv * vdt.itemsize)
    assert (faces["n"] == 3).all()
    out = {}
    for lid in np.unique(faces["leaf"]):
        f = faces["v"][faces["leaf"] == lid]
        a, b, c = xyz[f[:, 0]], xyz[f[:, 1]], xyz[f[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()
        out[int(lid)] = (len(f), float(area))
    return out


def close(a, b, digits=10):
    """Equal to `digits` significant digits, for areas summed here (numpy)
    against plantscan's own sums; NaN equals NaN."""
    if a is None or b is None or math.isnan(a) or math.isnan(b):
        return same(a, b)
    return abs(a - b) <= 10.0 ** (1 - digits) * max(abs(a), abs(b))


def same(a, b):
    """Equal, NaN equal to NaN (a missing value on both sides)."""
    if a is None or (isinstance(a, float) and math.isnan(a)):
        return b is None or (isinstance(b, float) and math.isnan(b))
    return a == b


def test_filters_are_registered(ms):
    names = set(pymeshlab.filter_list())
    for f in ["compute_plant_cleaning", "compute_plant_segmentation", "compute_plant_traits",
              "generate_plant_leaf_meshes"]:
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
    assert same(out["stem_diameter"], t["plant"]["stem_diameter"])
    assert same(out["plant_height"], t["plant"]["plant_height"])
    ids = [int(i) for i in out["leaf_ids"]]
    assert ids == [leaf["id"] for leaf in t["leaves"]]
    for key in ["length", "width"]:
        got = [float(v) for v in out["leaf_" + key]]
        want = [leaf[key] for leaf in t["leaves"]]
        assert all(same(g, w) for g, w in zip(got, want)), (key, got, want)
    got = [float(v) for v in out["leaf_area"]]
    want = [leaf["area"] for leaf in t["leaves"]]
    assert sum(1 for w in want if w is not None) >= 2, want
    assert all(same(g, w) for g, w in zip(got, want)), (got, want)
    assert same(out["plant_leaf_area"], t["plant"]["leaf_area"])
    # measuring does not change the layer
    np.testing.assert_array_equal(ms.current_mesh().vertex_matrix(), before)


def test_traits_scale_multiplies_lengths(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    units = ms.apply_filter("compute_plant_traits")
    cm = ms.apply_filter("compute_plant_traits", scale=10.0)
    assert cm["plant_height"] == pytest.approx(10.0 * units["plant_height"], rel=1e-9)
    assert cm["plant_leaf_area"] == pytest.approx(100.0 * units["plant_leaf_area"], rel=1e-9)
    off = ms.apply_filter("compute_plant_traits", area=False)
    assert math.isnan(off["plant_leaf_area"]) and np.isnan(off["leaf_area"]).all()
    assert off["plant_height"] == units["plant_height"]


def layer_area(ms):
    """Surface area of the current layer in double precision (MeshLab's own
    get_geometric_measures sums in float)."""
    m = ms.current_mesh()
    v, f = m.vertex_matrix(), m.face_matrix()
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


@pytest.mark.parametrize("species", ["tomato", "maize"])
def test_leaf_layers_equal_plantscan_measure_meshes(ms, plants, species):
    """Unlabelled layer: segmented first, one layer per leaf."""
    p = plants[species]
    want = read_leaf_meshes(p["leaves"])
    t = p["traits"]
    ms.load_new_mesh(str(p["ply"]))
    n = ms.current_mesh().vertex_number()
    out = ms.apply_filter("generate_plant_leaf_meshes", scale=1.0)
    assert out["segmented"]
    assert out["layers"] == len(want) >= 2 and ms.mesh_number() == 1 + len(want)
    assert out["faces"] == sum(f for f, _ in want.values())
    assert [int(i) for i in out["leaf_ids"]] == [leaf["id"] for leaf in t["leaves"]]
    got = [float(a) for a in out["leaf_area"]]
    assert all(same(g, leaf["area"]) for g, leaf in zip(got, t["leaves"])), (got, t["leaves"])
    assert same(out["total_leaf_area"], t["plant"]["leaf_area"])
    for k, (lid, (faces, area)) in enumerate(sorted(want.items())):
        ms.set_current_mesh(k + 1)
        m = ms.current_mesh()
        assert m.label() == f"leaf {lid}"
        assert m.face_number() == faces, lid
        assert close(layer_area(ms), area, 9), (lid, layer_area(ms), area)
        assert m.has_vertex_color()
    ms.set_current_mesh(0)
    assert ms.current_mesh().vertex_number() == n  # the input layer is unchanged


def test_leaf_meshes_of_a_segmented_layer_in_one_layer(ms, plants):
    """Labelled layer (compute_plant_segmentation first): its labels and up
    axis are used; one layer with per-face leaf ids."""
    p = plants["maize"]
    want = read_leaf_meshes(p["leaves"])
    ms.load_new_mesh(str(p["ply"]))
    ms.apply_filter("compute_plant_segmentation")
    out = ms.apply_filter("generate_plant_leaf_meshes", separate_layers=False)
    assert not out["segmented"] and out["layers"] == 1 and ms.mesh_number() == 2
    m = ms.current_mesh()
    assert m.label() == "leaves"
    fl = m.face_custom_scalar_attribute_array("leaf").astype(np.int64)
    np.testing.assert_array_equal(m.face_scalar_array().astype(np.int64), fl)
    ids, counts = np.unique(fl, return_counts=True)
    assert {int(i): int(c) for i, c in zip(ids, counts)} == {k: f for k, (f, _) in want.items()}
    assert close(layer_area(ms), sum(a for _, a in want.values()), 9)
    assert same(out["total_leaf_area"], p["traits"]["plant"]["leaf_area"])


def test_leaf_mesh_parameters_change_the_mesh(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    ms.apply_filter("compute_plant_segmentation")
    base = ms.apply_filter("generate_plant_leaf_meshes", separate_layers=False)
    ms.set_current_mesh(0)
    coarse = ms.apply_filter("generate_plant_leaf_meshes", separate_layers=False, depth=4)
    ms.set_current_mesh(0)
    trimmed = ms.apply_filter("generate_plant_leaf_meshes", separate_layers=False, trim=0.8)
    assert coarse["faces"] < base["faces"]
    assert trimmed["total_leaf_area"] < base["total_leaf_area"]
    ms.set_current_mesh(0)
    with pytest.raises(pymeshlab.PyMeshLabException, match="depth"):
        ms.apply_filter("generate_plant_leaf_meshes", depth=11)
    with pytest.raises(pymeshlab.PyMeshLabException, match="trim"):
        ms.apply_filter("generate_plant_leaf_meshes", trim=0.0)
    ms.set_current_mesh(0)
    assert ms.apply_filter("generate_plant_leaf_meshes", depth=5)["layers"] >= 2


def test_a_layer_without_leaves_raises_and_the_session_survives(ms, plants):
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    v = ms.current_mesh().vertex_matrix().copy()
    m = pymeshlab.Mesh(vertex_matrix=v)
    m.add_vertex_custom_scalar_attribute(np.zeros(len(v)), "leaf")  # labelled: no leaves
    ms.add_mesh(m)
    layers = ms.mesh_number()
    with pytest.raises(pymeshlab.PyMeshLabException, match="no leaves"):
        ms.apply_filter("generate_plant_leaf_meshes")
    assert ms.mesh_number() == layers
    ms.set_current_mesh(0)
    assert ms.apply_filter("generate_plant_leaf_meshes", depth=4)["layers"] >= 2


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
    "filt",
    ["compute_plant_cleaning", "compute_plant_segmentation", "compute_plant_traits",
     "generate_plant_leaf_meshes"],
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
    big = pymeshlab.Mesh(vertex_matrix=np.concatenate([stem, ground]))
    ms.add_mesh(big)
    try:
        out = ms.apply_filter("compute_plant_cleaning", voxel_size=0.5)
        assert out["kept_points"] > 0
    except pymeshlab.PyMeshLabException as e:  # a clear refusal is fine, a crash is not
        assert "plantscan" in str(e)
    assert ms.current_mesh().vertex_number() > 0
    # The whole 2 M points through segmentation and the leaf-mesh filter
    # (a stem without leaves: a clear "no leaves" error, or meshes).
    ms.add_mesh(big)
    try:
        out = ms.apply_filter("generate_plant_leaf_meshes")
        assert out["layers"] >= 0
    except pymeshlab.PyMeshLabException as e:
        assert "plantscan" in str(e)
    assert ms.mesh_number() >= 2


def test_the_vertex_selection_is_ignored(ms, plants):
    """The filters act on every vertex: with no vertex selected, or only
    some, the labels are those of the whole cloud."""
    ms.load_new_mesh(str(plants["tomato"]["ply"]))
    ref_count = ms.apply_filter("compute_plant_segmentation")["leaf_count"]
    ref = ms.current_mesh().vertex_custom_scalar_attribute_array("leaf").copy()
    for select in ("none", "some"):
        ms.load_new_mesh(str(plants["tomato"]["ply"]))
        if select == "none":
            ms.apply_filter("set_selection_none")
        else:
            ms.apply_filter("compute_selection_by_condition_per_vertex", condselect="z < 5")
        out = ms.apply_filter("compute_plant_segmentation")
        assert out["leaf_count"] == ref_count, select
        leaf = ms.current_mesh().vertex_custom_scalar_attribute_array("leaf")
        assert np.array_equal(leaf, ref), select
