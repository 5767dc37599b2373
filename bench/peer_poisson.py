"""Open3D and pymeshlab screened Poisson on the same oriented clouds as
plantscan (bench/peer_poisson.sh). One run each; prints times, areas, ratios."""
import json, sys, time
import numpy as np

work, depth = sys.argv[1], int(sys.argv[2])
truth = json.load(open(f"{work}/truth.json"))
rows = []
for name in ["leaves.ply", "plant.ply"]:
    path = f"{work}/{name}"
    ps = json.load(open(f"{work}/plantscan-{name}.json"))
    import open3d as o3d
    pcd = o3d.io.read_point_cloud(path)
    t = time.perf_counter()
    mesh, dens = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth)
    t_o3d = time.perf_counter() - t
    a_o3d = mesh.get_surface_area()
    import pymeshlab
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(path)
    t = time.perf_counter()
    ms.generate_surface_reconstruction_screened_poisson(depth=depth)
    t_ml = time.perf_counter() - t
    a_ml = ms.get_geometric_measures()["surface_area"]
    tr = truth[name]
    rows.append((name, ps["time_s"], t_o3d, t_ml, ps["area_untrimmed"], a_o3d, a_ml, ps["area_trimmed"], tr))
print(f"depth {depth}")
print(f"{'cloud':<11} {'plantscan_s':>11} {'open3d_s':>9} {'meshlab_s':>9} {'ps/min':>7} | "
      f"{'area_ps':>9} {'area_o3d':>9} {'area_ml':>9} {'ps_trim':>9} {'truth':>9}")
for r in rows:
    n, tp, to, tm, ap, ao, am, at, tr = r
    print(f"{n:<11} {tp:>11.2f} {to:>9.2f} {tm:>9.2f} {tp / min(to, tm):>7.2f} | "
          f"{ap:>9.2f} {ao:>9.2f} {am:>9.2f} {at:>9.2f} {tr:>9.2f}")
print("areas: untrimmed closed surfaces (ps, o3d, ml); ps_trim = plantscan trimmed at density 0.5;"
      " truth = one-sided synthetic area (leaves; plant = leaves + stem)")
