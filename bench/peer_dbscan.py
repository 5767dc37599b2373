#!/usr/bin/env python3
"""Side-by-side DBSCAN / Euclidean clustering timings: plantscan vs Open3D vs
scikit-learn on the same cloud with the same eps / min_points.

Called by bench/peer_dbscan.sh (which builds plantscan, generates the cloud
and runs the plantscan timings first); see bench/README.md.

usage: peer_dbscan.py CLOUD.PLY PLANTSCAN.JSON LABEL_DIR [--repeat N]
"""

import argparse
import json
import os
import time

import numpy as np


def best_of(n, f):
    best, out = float("inf"), None
    for _ in range(max(1, n)):
        t = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t)
    return best, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cloud")
    ap.add_argument("plantscan_json")
    ap.add_argument("label_dir")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()

    import open3d as o3d
    import sklearn
    from sklearn.cluster import DBSCAN
    from sklearn.metrics import adjusted_rand_score

    ps = json.load(open(a.plantscan_json))
    eps, min_pts = ps["eps"], ps["min_pts"]
    pcd = o3d.io.read_point_cloud(a.cloud)
    X = np.asarray(pcd.points, dtype=np.float64)
    assert len(X) == ps["points"], (len(X), ps["points"])
    ours_db = np.loadtxt(os.path.join(a.label_dir, "dbscan_labels.txt"), dtype=np.int64)
    ours_eu = np.loadtxt(os.path.join(a.label_dir, "euclidean_labels.txt"), dtype=np.int64)

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    rows = []

    def o3d_run(m):
        return np.asarray(pcd.cluster_dbscan(eps=eps, min_points=m, print_progress=False))

    def sk_run(m):
        return DBSCAN(eps=eps, min_samples=m, algorithm="kd_tree", n_jobs=-1).fit(X)

    t_o3d, o3d_db = best_of(a.repeat, lambda: o3d_run(min_pts))
    t_sk, sk = best_of(a.repeat, lambda: sk_run(min_pts))
    sk_db = sk.labels_
    core_sk = np.zeros(len(X), bool)
    core_sk[sk.core_sample_indices_] = True
    t_o3d1, o3d_eu = best_of(a.repeat, lambda: o3d_run(1))
    t_sk1, sk1 = best_of(a.repeat, lambda: sk_run(1))

    def ari(x, y):
        return adjusted_rand_score(x, y)

    # Core points: a point is core iff it is in a cluster and has >= min_pts
    # neighbours; plantscan's border rule differs from sklearn's scan order
    # only on points reachable from two clusters.
    both_noise = np.sum((ours_db < 0) & (sk_db < 0))
    noise_mismatch = int(np.sum((ours_db < 0) != (sk_db < 0)))
    core_mask = core_sk
    res = {
        "points": int(len(X)),
        "eps": eps,
        "min_pts": min_pts,
        "threads": ps["threads"],
        "versions": {
            "open3d": o3d.__version__,
            "scikit-learn": sklearn.__version__,
            "numpy": np.__version__,
        },
        "dbscan": {
            "plantscan_s": ps["dbscan_seconds"],
            "plantscan_segment_s": ps["dbscan_segment_seconds"],
            "open3d_s": t_o3d,
            "sklearn_s": t_sk,
            "clusters": {
                "plantscan": ps["dbscan_clusters"],
                "open3d": int(o3d_db.max() + 1),
                "sklearn": int(sk_db.max() + 1),
            },
            "core_points": {"plantscan": ps["dbscan_core_points"], "sklearn": int(core_sk.sum())},
            "ari_plantscan_sklearn": ari(ours_db, sk_db),
            "ari_plantscan_sklearn_core_points": ari(ours_db[core_mask], sk_db[core_mask]),
            "ari_open3d_sklearn": ari(o3d_db, sk_db),
            "noise_mismatch_points": noise_mismatch,
            "noise_points_both": int(both_noise),
        },
        "euclidean": {
            "plantscan_components_s": ps["euclidean_components_seconds"],
            "plantscan_segment_s": ps["euclidean_segment_seconds"],
            "open3d_min_points_1_s": t_o3d1,
            "sklearn_min_samples_1_s": t_sk1,
            "clusters": {
                "plantscan": ps["euclidean_components"],
                "open3d": int(o3d_eu.max() + 1),
                "sklearn": int(sk1.labels_.max() + 1),
            },
            "ari_plantscan_sklearn": ari(ours_eu, sk1.labels_),
            "ari_open3d_sklearn": ari(o3d_eu, sk1.labels_),
        },
    }
    rows = [
        ("DBSCAN", "plantscan cluster_points (grid)", ps["dbscan_seconds"], ps["dbscan_seconds"]),
        ("DBSCAN", "plantscan segment (+ stem/leaf mapping)", ps["dbscan_segment_seconds"], ps["dbscan_seconds"]),
        ("DBSCAN", "Open3D cluster_dbscan", t_o3d, ps["dbscan_seconds"]),
        ("DBSCAN", "scikit-learn DBSCAN (kd_tree, n_jobs=-1)", t_sk, ps["dbscan_seconds"]),
        ("Euclidean", "plantscan components (grid)", ps["euclidean_components_seconds"], ps["euclidean_components_seconds"]),
        ("Euclidean", "plantscan segment (+ stem/leaf mapping)", ps["euclidean_segment_seconds"], ps["euclidean_components_seconds"]),
        ("Euclidean", "Open3D cluster_dbscan(min_points=1)", t_o3d1, ps["euclidean_components_seconds"]),
        ("Euclidean", "scikit-learn DBSCAN(min_samples=1)", t_sk1, ps["euclidean_components_seconds"]),
    ]
    print(f"cloud: {len(X)} points, eps = {eps:.6g}, min_points = {min_pts}, "
          f"{ps['threads']} threads; best of {a.repeat}")
    print(f"{'task':<10} {'implementation':<44} {'time (s)':>9} {'x plantscan':>12}")
    for task, name, t, ref in rows:
        print(f"{task:<10} {name:<44} {t:>9.3f} {t / ref:>11.1f}x")
    d = res["dbscan"]
    print(f"DBSCAN clusters: plantscan {d['clusters']['plantscan']}, Open3D {d['clusters']['open3d']}, "
          f"sklearn {d['clusters']['sklearn']}; core points plantscan {d['core_points']['plantscan']}, "
          f"sklearn {d['core_points']['sklearn']}")
    print(f"ARI plantscan vs sklearn: {d['ari_plantscan_sklearn']:.6f} (all points), "
          f"{d['ari_plantscan_sklearn_core_points']:.6f} (core points); Open3D vs sklearn: "
          f"{d['ari_open3d_sklearn']:.6f}; noise disagreements: {noise_mismatch}")
    e = res["euclidean"]
    print(f"Euclidean components: plantscan {e['clusters']['plantscan']}, Open3D {e['clusters']['open3d']}, "
          f"sklearn {e['clusters']['sklearn']}; ARI plantscan vs sklearn {e['ari_plantscan_sklearn']:.6f}, "
          f"Open3D vs sklearn {e['ari_open3d_sklearn']:.6f}")
    for task, ours, peers in [
        ("DBSCAN", ps["dbscan_seconds"], [("Open3D", t_o3d), ("scikit-learn", t_sk)]),
        ("Euclidean", ps["euclidean_components_seconds"], [("Open3D", t_o3d1), ("scikit-learn", t_sk1)]),
    ]:
        ratios = ", ".join(f"{t / ours:.1f}x faster than {name}" for name, t in peers)
        verdict = "OK" if all(t / ours >= 5.0 for _, t in peers) else "BELOW 5x"
        print(f"RATIO {task}: plantscan {ratios} [{verdict}]")
    print("JSON " + json.dumps(res))


if __name__ == "__main__":
    main()
