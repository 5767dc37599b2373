"""meshlabserver's output PLY (vertex quality, colours) against `plantscan
segment`'s segmented.ply (leaf ids, display colours) of the same cloud."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import numpy as np  # noqa: E402


def read_ply(path):
    data = Path(path).read_bytes()
    end = data.index(b"end_header") + len(b"end_header")
    end = data.index(b"\n", end) + 1
    header = data[:end].decode("latin-1").splitlines()
    types = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
             "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
             "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
             "float32": "f4", "float64": "f8"}
    fmt = next(h.split()[1] for h in header if h.startswith("format"))
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    props = []
    in_vertex = False
    for h in header:
        if h.startswith("element"):
            in_vertex = h.split()[1] == "vertex"
        elif h.startswith("property") and in_vertex:
            props.append(h.split())
    dtype = [(p[-1], types[p[1]]) for p in props]
    if fmt == "ascii":
        rows = data[end:].decode().split("\n")[:n]
        arr = np.array([tuple(float(x) for x in r.split()[: len(dtype)]) for r in rows],
                       dtype=[(k, "f8") for k, _ in dtype])
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        arr = np.frombuffer(data, dtype=[(k, order + t) for k, t in dtype], count=n, offset=end)
    return arr


def main():
    got, want = read_ply(sys.argv[1]), read_ply(sys.argv[2])
    assert len(got) == len(want), (len(got), len(want))
    q = got["quality"].astype(np.int64)
    ok = True
    if not np.array_equal(q, want["leaf"].astype(np.int64)):
        print("quality != leaf id at", np.flatnonzero(q != want["leaf"])[:10])
        ok = False
    for c in ["red", "green", "blue"]:
        if not np.array_equal(got[c].astype(np.int64), want[c].astype(np.int64)):
            print(c, "differs")
            ok = False
    leaves = len(set(want["leaf"].tolist()) - {0})
    print(f"{len(got)} vertices, {leaves} leaves, quality and colours {'equal' if ok else 'DIFFER'}")
    return 0 if ok and leaves >= 2 else 1


if __name__ == "__main__":
    sys.exit(main())
