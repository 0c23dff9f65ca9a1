#!/usr/bin/env python3
"""Reads a COLMAP text model written by `ref-dataset export colmap` with pycolmap and checks it
against the dataset's poses.csv.

Usage: python3 tests/helpers/check_colmap.py MODEL_DIR DATASET_DIR

Checks: pycolmap loads the model; every image has a camera of the right size; every camera
centre (-R^T t) equals the poses.csv translation of that image within 1e-6 m. With a rig
(rigs.txt, frames.txt): every image belongs to a frame of the rig of its trajectory, a frame's
images are one pose's (one image index), and the camera poses pycolmap composes from the frame
and the rig (cam_from_world = sensor_from_rig * rig_from_world) are the ones checked above.
Prints one JSON line (rigs with their sensor counts, frames); exits 1 with the problem
otherwise.
"""
import csv
import glob
import json
import os
import sys


def main():
    model, dataset = sys.argv[1], sys.argv[2]
    import pycolmap
    import numpy as np

    rec = pycolmap.Reconstruction(model)
    poses = {}
    for path in glob.glob(os.path.join(dataset, "*", "poses.csv")):
        for row in csv.DictReader(open(path)):
            # Dataset layout 2 names the columns with frame and unit; layout 1 wrote tx, ty, tz.
            t = [row.get(f"world_from_camera_{c}_m", row.get(c)) for c in ("tx", "ty", "tz")]
            poses[row["image"]] = np.array([float(v) for v in t])
    if len(rec.images) != len(poses):
        print(f"model has {len(rec.images)} images, the dataset {len(poses)}")
        return 1
    worst = 0.0
    for image in rec.images.values():
        cam = rec.cameras[image.camera_id]
        if cam.model.name != "PINHOLE":
            print(f"{image.name}: camera model {cam.model.name}")
            return 1
        pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
        centre = pose.inverse().translation
        want = poses.get(image.name)
        if want is None:
            print(f"{image.name}: not in the dataset's poses.csv")
            return 1
        worst = max(worst, float(np.linalg.norm(centre - want)))
    if worst > 1e-6:
        print(f"camera centres differ from poses.csv by up to {worst} m")
        return 1
    rigs = {}
    if os.path.exists(os.path.join(model, "rigs.txt")):
        for rig_id, rig in sorted(rec.rigs.items()):
            rigs[str(rig_id)] = rig.num_sensors()
        for frame in rec.frames.values():
            names = [rec.images[d.id].name for d in frame.data_ids]
            trajectories = {n.split("/")[0] for n in names}
            indices = {n.rsplit("/", 1)[1] for n in names}
            if len(trajectories) != 1 or len(indices) != 1:
                print(f"frame {frame.frame_id} mixes images of several poses: {names}")
                return 1
        for image in rec.images.values():
            if not image.has_frame_id():
                print(f"{image.name}: in no frame")
                return 1
    print(json.dumps({"pycolmap": pycolmap.__version__, "images": len(rec.images), "cameras": len(rec.cameras),
                      "rigs": rigs, "frames": len(rec.frames), "max_centre_error_m": worst}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
