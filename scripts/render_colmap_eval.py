#!/usr/bin/env python3
"""Where did COLMAP's sparse points land? Reads a scripts/test-render-colmap.sh
output folder (cameras.json, truth.json, depth/*.bin and the text model in
txt/), prints the estimated camera, how consistent the registered camera
centres are with the true ones (ratio of pairwise distances, which a
similarity leaves constant), and for every 3D point the true surface seen at
its first observation (back-projected with the true depth): plant, pot,
ground, backdrop mat or sky. Standard library only; reports, never fails."""
import json, math, sys, array, itertools, statistics
d = sys.argv[1]
cams = json.load(open(f"{d}/cameras.json"))
byname = {im["name"]: im for im in cams["images"]}
W, H = cams["images"][0]["width"], cams["images"][0]["height"]
print("COLMAP camera:", open(f"{d}/txt/cameras.txt").read().strip().splitlines()[-1])
lines = [l for l in open(f"{d}/txt/images.txt") if not l.startswith("#")]
imgs = {}
for a, b in zip(lines[0::2], lines[1::2]):
    f = a.split()
    iid, q, t, name = int(f[0]), list(map(float, f[1:5])), list(map(float, f[5:8])), f[9]
    w, x, y, z = q
    R = [[1-2*(y*y+z*z), 2*(x*y-w*z), 2*(x*z+w*y)],[2*(x*y+w*z), 1-2*(x*x+z*z), 2*(y*z-w*x)],[2*(x*z-w*y), 2*(y*z+w*x), 1-2*(x*x+y*y)]]
    c = [-sum(R[j][i]*t[j] for j in range(3)) for i in range(3)]
    xs = b.split()
    pts = [(float(xs[k]), float(xs[k+1]), int(xs[k+2])) for k in range(0, len(xs), 3)]
    imgs[iid] = (name, c, pts)
names = sorted(imgs)
ratios = []
for a, b in itertools.combinations(names, 2):
    ca, cb = imgs[a][1], imgs[b][1]
    ta, tb = byname[imgs[a][0]]["center"], byname[imgs[b][0]]["center"]
    ratios.append(math.dist(ta, tb) / math.dist(ca, cb))
m = statistics.median(ratios)
print(f"camera-centre distance ratio true/colmap: median {m:.4f}, max rel dev {max(abs(r/m-1) for r in ratios):.4f}")
depth = {}
def dmap(name):
    if name not in depth:
        a = array.array("f"); a.frombytes(open(f"{d}/depth/{name[:-4]}.bin","rb").read()); depth[name] = a
    return depth[name]
tj = json.load(open(f"{d}/truth.json")); HALF = tj["ground_half_size"] or 0; POT = (tj["pot"] or {}).get("top_radius", -1); PH = (tj["pot"] or {}).get("height", -1)
cls = {"plant": 0, "pot": 0, "ground": 0, "mat": 0, "sky": 0}
n = 0
for l in open(f"{d}/txt/points3D.txt"):
    if l.startswith("#"): continue
    f = l.split(); tr = f[8:]
    iid, p2 = int(tr[0]), int(tr[1])
    name, _, pts = imgs[iid]
    u, v, _ = pts[p2]
    im = byname[name]
    col, row = min(int(u), W-1), min(int(v), H-1)
    z = dmap(name)[row*W+col]
    n += 1
    if z == 0: cls["sky"] += 1; continue
    xc = [(u-im["cx"])/im["fx"]*z, (v-im["cy"])/im["fy"]*z, z]
    R = im["rotation"]; t = im["tvec"]
    X = [sum(R[j][i]*(xc[j]-t[j]) for j in range(3)) for i in range(3)]
    r = math.hypot(X[0], X[1])
    if X[2] > 1 and X[2] <= PH + 0.2 and r < POT + 0.3: cls["pot"] += 1
    elif X[2] > 1: cls["plant"] += 1
    elif max(abs(X[0]), abs(X[1])) <= HALF: cls["ground"] += 1
    else: cls["mat"] += 1
print(n, "points:", {k: f"{v} ({100*v/n:.0f}%)" for k, v in cls.items()})
