#!/usr/bin/env python3
"""Peer for `ref-dataset render`: the same image set rendered with llvmpipe and written with PIL.

Usage:
    bench/.venv/bin/python bench/dataset_peer.py DATASET TRAJ --scene GLB --out DIR [--limit N]

Reads DATASET/TRAJ/poses.csv and intrinsics.json (written by `ref-dataset render`), renders
every listed view of the first N poses with Mesa's llvmpipe (pyrender + OSMesa, FLAT shading,
4x MSAA through the patched FBO path of llvmpipe_render.py), and writes, like ref-dataset,
an 8-bit RGB PNG (PIL, compress_level=1: fast deflate) and a 16-bit depth PNG in the
dataset's unit per view. Prints one JSON object: the loop's wall time (render + read-back +
encode + write) and images per second. The whole process (Python start, GLB load, GL
initialisation) is what an outside timer sees.
"""

import argparse
import csv
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import llvmpipe_render as lp  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("traj")
    ap.add_argument("--scene", required=True, help="the scene as GLB (ref-dataset scene synth --out ...)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--limit", type=int, default=None, help="first N poses only")
    ap.add_argument("--samples", type=int, default=4)
    args = ap.parse_args()

    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    real_stdout, sys.stdout = sys.stdout, sys.stderr
    import numpy as np
    import pyrender
    from PIL import Image

    root = os.path.join(args.dataset, args.traj)
    with open(os.path.join(root, "intrinsics.json")) as f:
        intr = json.load(f)
    unit_m = intr["depth"]["unit_m"]
    rows = list(csv.DictReader(open(os.path.join(root, "poses.csv"))))
    if args.limit is not None:
        rows = [r for r in rows if int(r["pose_index"]) < args.limit]
    cams = intr["cameras"]
    first = cams[rows[0]["camera"]]
    width, height = first["width"], first["height"]

    storage = lp._patch_pyrender(args.samples)
    renderer = pyrender.OffscreenRenderer(width, height)
    lp.check_samples_supported(args.samples)
    scene, triangles, _ = lp.load_scene(args.scene)
    cam = pyrender.IntrinsicsCamera(fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=1.0, zfar=10.0)
    cam_node = scene.add(cam, pose=np.eye(4))
    cv_from_gl = np.array(lp.CV_FROM_GL)
    flags = pyrender.RenderFlags.FLAT

    def set_view(r):
        c = cams[r["camera"]]
        cam.fx, cam.fy, cam.cx, cam.cy = c["fx_px"], c["fy_px"], c["cx_px"], c["cy_px"]
        cam.znear, cam.zfar = c["near_m"], c["far_m"]
        keys = ("r00", "r01", "r02", "tx", "r10", "r11", "r12", "ty", "r20", "r21", "r22", "tz")
        # Dataset layout 2 names the columns world_from_camera_r00 .. world_from_camera_tz_m.
        col = lambda k: f"world_from_camera_{k}_m" if k.startswith("t") else f"world_from_camera_{k}"
        m = [float(r.get(col(k), r.get(k))) for k in keys]
        pose = np.array(m + [0.0, 0.0, 0.0, 1.0]).reshape(4, 4) @ cv_from_gl
        scene.set_pose(cam_node, pose)

    set_view(rows[0])
    renderer.render(scene, flags=flags)  # warm-up: uploads, shader compilation
    lp.check_fbo_samples(renderer, storage)

    t0 = time.perf_counter()
    for r in rows:
        set_view(r)
        color, depth = renderer.render(scene, flags=flags)
        out = os.path.join(args.out, r["image"])
        os.makedirs(os.path.dirname(out), exist_ok=True)
        Image.fromarray(np.ascontiguousarray(color)).save(out, compress_level=1)
        q = np.where(depth > 0, np.clip(np.rint(depth / unit_m), 1, 65535), 0).astype(np.uint16)
        dout = os.path.join(args.out, r["depth"])
        os.makedirs(os.path.dirname(dout), exist_ok=True)
        Image.fromarray(q).save(dout, compress_level=1)
    wall = time.perf_counter() - t0
    renderer.delete()
    sys.stdout = real_stdout
    print(json.dumps({"peer": lp.PEER, "images": len(rows), "width": width, "height": height,
                      "samples": args.samples, "triangles": triangles, "loop_s": wall,
                      "images_per_s": len(rows) / wall}))


if __name__ == "__main__":
    main()
