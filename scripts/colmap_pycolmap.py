#!/usr/bin/env python3
"""pycolmap (4.x) side of scripts/test-colmap.sh.

  colmap_pycolmap.py rewrite IN_MODEL OUT_BIN OUT_TXT   read a model, write it as 4.x (bin + txt)
  colmap_pycolmap.py synth OUT_BIN OUT_TXT              pycolmap's own synthetic 4.x model (2-camera rigs)
  colmap_pycolmap.py sfm IMAGES OUT                     SfM on the CPU (PINHOLE, one camera, 2048 SIFT
                                                        features, exhaustive matching, incremental mapping):
                                                        OUT/database.db, models in OUT/sparse/N; stats of the largest
  colmap_pycolmap.py stats MODEL                        statistics of a model

Prints pycolmap's statistics of the model as JSON on stdout.
"""
import json
import os
import sys

import pycolmap


def stats(r):
    return {
        "cameras": r.num_cameras(),
        "images": r.num_images(),
        "registered_images": r.num_reg_images(),
        "points": r.num_points3D(),
        "observations": r.compute_num_observations(),
        "mean_track_length": r.compute_mean_track_length(),
        "mean_observations_per_image": r.compute_mean_observations_per_reg_image(),
        "mean_reprojection_error": r.compute_mean_reprojection_error(),
        "rigs": r.num_rigs(),
        "frames": r.num_frames(),
        "version": pycolmap.__version__,
    }


def write(r, out_bin, out_txt):
    os.makedirs(out_bin, exist_ok=True)
    os.makedirs(out_txt, exist_ok=True)
    r.write_binary(out_bin)
    r.write_text(out_txt)


def main(argv):
    if len(argv) >= 4 and argv[0] == "rewrite":
        r = pycolmap.Reconstruction(argv[1])
        write(r, argv[2], argv[3])
    elif len(argv) >= 3 and argv[0] == "synth":
        o = pycolmap.SyntheticDatasetOptions()
        o.num_rigs = 2
        o.num_cameras_per_rig = 2
        o.num_frames_per_rig = 6
        o.num_points3D = 300
        r = pycolmap.synthesize_dataset(o)
        write(r, argv[1], argv[2])
    elif len(argv) >= 3 and argv[0] == "sfm":
        out = argv[2]
        os.makedirs(os.path.join(out, "sparse"), exist_ok=True)
        db = os.path.join(out, "database.db")
        reader = pycolmap.ImageReaderOptions()
        reader.camera_model = "PINHOLE"
        ext = pycolmap.FeatureExtractionOptions()
        ext.use_gpu = False
        ext.sift.max_num_features = 2048
        pycolmap.extract_features(db, argv[1], camera_mode=pycolmap.CameraMode.SINGLE,
                                  reader_options=reader, extraction_options=ext,
                                  device=pycolmap.Device.cpu)
        match = pycolmap.FeatureMatchingOptions()
        match.use_gpu = False
        pycolmap.match_exhaustive(db, matching_options=match, device=pycolmap.Device.cpu)
        models = pycolmap.incremental_mapping(db, argv[1], os.path.join(out, "sparse"))
        if not models:
            print("pycolmap: the mapper registered no model", file=sys.stderr)
            return 1
        r = max(models.values(), key=lambda m: m.num_reg_images())
    elif len(argv) >= 2 and argv[0] == "stats":
        r = pycolmap.Reconstruction(argv[1])
    else:
        print(__doc__, file=sys.stderr)
        return 2
    print(json.dumps(stats(r)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
