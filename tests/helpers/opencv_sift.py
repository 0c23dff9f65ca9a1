#!/usr/bin/env python3
"""OpenCV's SIFT on one image, the reference that crates/ref-sift's tests compare against.

The image is either a PNG/JPEG (--image; read with cv2.imread(IMREAD_COLOR), so alpha is
dropped, optionally cropped with --crop) or raw 8-bit RGB bytes, rows top to bottom (--rgb with
--size W H), as the Rust tests write for resampled images. It is converted with
cv2.cvtColor(COLOR_BGR2GRAY) (OpenCV's 8-bit fixed-point conversion, which ref-sift's
GrayImage::from_rgb reproduces bit for bit) and given as uint8 to
cv2.SIFT_create(nfeatures, nOctaveLayers=3, contrastThreshold=0.04, edgeThreshold=10,
sigma=1.6, enable_precise_upscale=False).detectAndCompute.

Outputs, with --out PREFIX:
  PREFIX.json      {"opencv": version, "width", "height", "gray_sha256", "n", "dim",
                    "keypoints": [[x, y, size, angle, response, octave], ...]}
  PREFIX.desc.f32  n x dim float32 little-endian: OpenCV's descriptors (integers 0..255).
"gray_sha256" hashes the gray bytes as ref_features::fingerprint_hash(&[bytes]) does (an 8-byte
little-endian length, then the bytes), so the test can check both sides saw the same pixels.

With --time N it times detectAndCompute N times after one warm-up run (cv2.setNumThreads from
--threads) and prints {"median_ms": ..., "runs_ms": [...]} on stdout.
"""

import argparse
import hashlib
import json
import statistics
import sys
import time

import cv2
import numpy as np


def load_gray(args):
    if args.image is not None:
        bgr = cv2.imread(args.image, cv2.IMREAD_COLOR)
        if bgr is None:
            sys.exit(f"cannot read {args.image}")
    else:
        if args.size is None:
            sys.exit("--rgb needs --size W H")
        w, h = args.size
        raw = np.fromfile(args.rgb, dtype=np.uint8)
        if raw.size != w * h * 3:
            sys.exit(f"{args.rgb}: {raw.size} bytes, not {w}x{h}x3")
        bgr = np.ascontiguousarray(raw.reshape(h, w, 3)[:, :, ::-1])
    if args.crop is not None:
        x, y, w, h = args.crop
        if x < 0 or y < 0 or x + w > bgr.shape[1] or y + h > bgr.shape[0]:
            sys.exit(f"crop {args.crop} outside the {bgr.shape[1]}x{bgr.shape[0]} image")
        bgr = np.ascontiguousarray(bgr[y : y + h, x : x + w])
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--image", help="PNG or JPEG file")
    src.add_argument("--rgb", help="raw 8-bit RGB file (needs --size)")
    ap.add_argument("--size", nargs=2, type=int, metavar=("W", "H"))
    ap.add_argument("--crop", nargs=4, type=int, metavar=("X", "Y", "W", "H"))
    ap.add_argument("--out", help="output prefix")
    ap.add_argument("--n-features", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--time", type=int, default=0, metavar="N")
    args = ap.parse_args()

    cv2.setNumThreads(args.threads)
    gray = load_gray(args)
    sift = cv2.SIFT_create(
        nfeatures=args.n_features,
        nOctaveLayers=3,
        contrastThreshold=0.04,
        edgeThreshold=10,
        sigma=1.6,
        enable_precise_upscale=False,
    )
    kps, desc = sift.detectAndCompute(gray, None)

    if args.time > 0:
        runs = []
        for _ in range(args.time):
            t0 = time.perf_counter()
            sift.detectAndCompute(gray, None)
            runs.append((time.perf_counter() - t0) * 1e3)
        print(json.dumps({"median_ms": statistics.median(runs), "runs_ms": runs, "n": len(kps)}))

    if args.out is not None:
        data = gray.tobytes()
        digest = hashlib.sha256(len(data).to_bytes(8, "little") + data).hexdigest()
        if desc is None:
            desc = np.zeros((0, 128), np.float32)
        header = {
            "opencv": cv2.__version__,
            "width": int(gray.shape[1]),
            "height": int(gray.shape[0]),
            "gray_sha256": digest,
            "n": len(kps),
            "dim": int(desc.shape[1]),
            "keypoints": [
                [float(k.pt[0]), float(k.pt[1]), float(k.size), float(k.angle), float(k.response), int(k.octave)]
                for k in kps
            ],
        }
        with open(args.out + ".json", "w") as f:
            json.dump(header, f)
        np.ascontiguousarray(desc, dtype="<f4").tofile(args.out + ".desc.f32")


if __name__ == "__main__":
    main()
