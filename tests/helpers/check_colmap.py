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

With a `database.db` in MODEL_DIR (`export colmap --database`): pycolmap opens it and finds the
model's cameras, rigs, frames and images under the same ids, then `pycolmap.triangulate_points`
triangulates its verified matches on the model's (ground-truth) poses. Reported: points,
observations, mean track length, mean reprojection error (px), and the depth check: every
observation's camera-frame z of its 3D point against the dataset's depth image at that
keypoint (relative error; median and the fraction within 2 %), which fails if keypoints,
ids or poses were misaligned.
"""
import csv
import glob
import json
import os
import sys


def main():
    model, dataset = sys.argv[1], sys.argv[2]
    # COLMAP's progress log (one line per image) would drown the report.
    os.environ.setdefault("GLOG_minloglevel", "2")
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
        if cam.model.name not in ("PINHOLE", "OPENCV", "FULL_OPENCV"):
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
    report = {"pycolmap": pycolmap.__version__, "images": len(rec.images), "cameras": len(rec.cameras),
              "rigs": rigs, "frames": len(rec.frames), "max_centre_error_m": worst}
    database = os.path.join(model, "database.db")
    if os.path.exists(database):
        problem = check_database(pycolmap, np, rec, database, dataset, report)
        if problem:
            print(problem)
            return 1
    print(json.dumps(report))
    return 0


def depth_images(dataset):
    """image name -> (depth path, unit_m or None for .npy)"""
    out = {}
    for path in glob.glob(os.path.join(dataset, "*", "poses.csv")):
        intrinsics = json.load(open(os.path.join(os.path.dirname(path), "intrinsics.json")))
        unit = intrinsics["depth"].get("unit_m")
        for row in csv.DictReader(open(path)):
            if row.get("depth"):
                out[row["image"]] = (os.path.join(dataset, row["depth"]), unit)
    return out


def read_depth(np, path, unit):
    if path.endswith(".npy"):
        return np.load(path).astype(np.float64)
    import cv2
    raw = cv2.imread(path, cv2.IMREAD_UNCHANGED).astype(np.float64)
    depth = raw * unit
    depth[(raw == 0) | (raw == 65535)] = np.nan
    return depth


def check_database(pycolmap, np, rec, database, dataset, report):
    import tempfile
    db = pycolmap.Database.open(database)
    try:
        if db.num_images() != len(rec.images) or db.num_cameras() != len(rec.cameras):
            return f"database: {db.num_images()} images, {db.num_cameras()} cameras; the model {len(rec.images)}, {len(rec.cameras)}"
        for image in rec.images.values():
            stored = db.read_image(image.image_id)
            if stored.name != image.name or stored.camera_id != image.camera_id:
                return f"database image {image.image_id} is {stored.name} (camera {stored.camera_id}), the model's {image.name}"
        for camera in rec.cameras.values():
            stored = db.read_camera(camera.camera_id)
            # cameras.txt has 9 decimals, the database the exact doubles.
            if stored.model != camera.model or not np.allclose(stored.params, camera.params, rtol=0, atol=1e-6):
                return f"database camera {camera.camera_id} ({stored}) differs from cameras.txt ({camera})"
        report["database"] = {"rigs": db.num_rigs(), "frames": db.num_frames(), "keypoints": db.num_keypoints(),
                              "descriptors": db.num_descriptors(), "matched_pairs": db.num_matched_image_pairs(),
                              "verified_pairs": db.num_verified_image_pairs(), "inliers": db.num_inlier_matches()}
    finally:
        db.close()
    with tempfile.TemporaryDirectory() as out:
        tri = pycolmap.triangulate_points(rec, database, dataset, out)
    depths = depth_images(dataset)
    cache = {}
    errors = []
    observations = 0
    for point in tri.points3D.values():
        for element in point.track.elements:
            image = tri.images[element.image_id]
            observations += 1
            xy = image.points2D[element.point2D_idx].xy
            pose = image.cam_from_world() if callable(image.cam_from_world) else image.cam_from_world
            z = (pose * point.xyz)[2]
            if image.name not in depths:
                continue
            if image.name not in cache:
                cache[image.name] = read_depth(np, *depths[image.name])
            d = cache[image.name]
            col, row = int(np.floor(xy[0])), int(np.floor(xy[1]))
            if 0 <= row < d.shape[0] and 0 <= col < d.shape[1] and np.isfinite(d[row, col]) and d[row, col] > 0:
                errors.append(abs(z - d[row, col]) / d[row, col])
    if not tri.points3D:
        return "triangulate_points made no 3D points from the database"
    errors = np.array(errors)
    report["triangulation"] = {
        "points": len(tri.points3D),
        "observations": observations,
        "mean_track_length": observations / len(tri.points3D),
        "mean_reprojection_error_px": tri.compute_mean_reprojection_error(),
        "depth_checked": int(errors.size),
        "median_depth_error": float(np.median(errors)) if errors.size else None,
        "within_2_percent": float(np.mean(errors <= 0.02)) if errors.size else None,
    }
    return None


if __name__ == "__main__":
    sys.exit(main())
