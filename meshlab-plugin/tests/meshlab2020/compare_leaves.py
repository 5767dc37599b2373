"""meshlabserver's leaf-mesh layer (face quality = leaf id) against
`plantscan measure --meshes`'s leaves.ply (per-face int `leaf`) of the same
cloud: the same number of faces per leaf, areas within 1e-4 (MeshLab
2020.09 keeps positions as float)."""

import sys
from pathlib import Path

import numpy as np

TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
         "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
         "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
         "float32": "f4", "float64": "f8"}


def read_mesh(path, leaf_prop):
    """Vertices (n, 3) and, per face, its 3 indices and `leaf_prop`."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("latin-1").splitlines()
    fmt = next(h.split()[1] for h in header if h.startswith("format"))
    assert fmt in ("binary_little_endian", "binary_big_endian"), fmt
    o = "<" if fmt == "binary_little_endian" else ">"
    elems = []
    for h in header:
        w = h.split()
        if w and w[0] == "element":
            elems.append((w[1], int(w[2]), []))
        elif w and w[0] == "property":
            elems[-1][2].append(w[1:])
    offset = end
    verts = faces = None
    for name, n, props in elems:
        fields = []
        for p in props:
            if p[0] == "list":
                fields += [("_n", TYPES[p[1]]), (p[3], o + TYPES[p[2]], 3)]
            else:
                fields.append((p[1], o + TYPES[p[0]]))
        dt = np.dtype(fields)
        arr = np.frombuffer(data, dtype=dt, count=n, offset=offset)
        offset += n * dt.itemsize
        if name == "vertex":
            verts = np.stack([arr["x"], arr["y"], arr["z"]], 1).astype(np.float64)
        elif name == "face":
            assert (arr["_n"] == 3).all(), "only triangles"
            idx = next(p[3] for p in props if p[0] == "list")
            faces = (np.array(arr[idx]), np.array(arr[leaf_prop]).astype(np.int64))
    return verts, faces


def per_leaf(verts, faces):
    idx, leaf = faces
    a, b, c = verts[idx[:, 0]], verts[idx[:, 1]], verts[idx[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return {int(lid): (int((leaf == lid).sum()), float(area[leaf == lid].sum()))
            for lid in np.unique(leaf)}


def main():
    got = per_leaf(*read_mesh(sys.argv[1], "quality"))
    want = per_leaf(*read_mesh(sys.argv[2], "leaf"))
    ok = len(want) >= 2 and sorted(got) == sorted(want)
    for lid in sorted(want):
        g = got.get(lid, (0, 0.0))
        w = want[lid]
        same = g[0] == w[0] and abs(g[1] - w[1]) <= 1e-4 * w[1]
        ok &= same
        print(f"leaf {lid}: {g[0]} faces, area {g[1]:.6f} (CLI {w[0]}, {w[1]:.6f})"
              f"{'' if same else '  DIFFERENT'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
