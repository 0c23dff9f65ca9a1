#!/usr/bin/env python3
"""Evaluate a method of your own on a ref-dataset benchmark through hloc's exchange files.

The recipe of docs/your-method.md, runnable: it computes features for every image of a
rendered dataset, writes them as hloc's features.h5 with h5py (optionally the matches of every
query-reference pair as hloc's matches.h5), runs `ref-dataset eval --features ... [--matches
...]` and prints the recall table.

Methods (--method):
  sift   OpenCV's SIFT (cv2.SIFT_create), descriptors L2-normalised; scores = response.
  orb    OpenCV's ORB; its 256 bits become +-1 / 16 floats (unit length, so cosine similarity
         is 1 - 2 * Hamming / 256).
  ours   the features `ref-dataset extract --dataset D --out DIR` wrote (our safetensors files,
         read here with numpy alone), copied into hloc's layout: evaluating them must give the
         recall `ref-dataset eval --method <that method>` gives (tests/hloc.rs checks this).

With --matches it also matches every pair of `ref-dataset export pairs`'s pooled list with
OpenCV's brute-force mutual nearest neighbours (cv2.BFMatcher(crossCheck=True)) and writes
matches.h5 (hloc's current names_to_pair groups, matches0 int16 or int32, matching_scores0);
`eval` then verifies those matches with its RANSAC instead of matching itself.

hloc's layout (hloc/extract_features.py, hloc/match_features.py), image names relative to the
dataset root (`brown/cam3_yaw45/00005.png`, nested groups as h5py makes them):
  features.h5  /<name>/keypoints    N x 2 float (pixel-index x, y: top-left pixel centre (0, 0))
               /<name>/descriptors  D x N float (transposed!)
               /<name>/scores       N float
               /<name>/image_size   [width, height]
  matches.h5   /<name0 with / -> ->/<name1 with / -> ->/matches0          N0 int, -1 = none
                                                      /matching_scores0  N0 float
Files are written with libver="latest", as hloc writes them; --as-half stores floats as float16
(hloc's default `as_half`).

Usage:
  hloc_method.py --dataset D --bin path/to/ref-dataset --work DIR [--method sift|orb|ours]
                 [--ours-features FEATDIR] [--matches] [--as-half] [--nfeatures 2048]
                 [-- extra eval arguments]
Prints the table and, last, one JSON line {"results": <folder>, "features": ..., "matches": ...}.
"""

import argparse
import csv
import json
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np


def dataset_images(root: Path):
    """Every image of the dataset, as poses.csv names them (paths relative to the root)."""
    names = []
    for poses in sorted(root.glob("*/poses.csv")):
        with open(poses, newline="") as f:
            names += [row["image"] for row in csv.DictReader(f)]
    if not names:
        sys.exit(f"{root}: no */poses.csv: not a rendered dataset")
    return names


def read_ours(path: Path):
    """One of our feature files (safetensors: 8-byte header length, JSON header, data)."""
    raw = path.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    data = raw[8 + n :]
    out = {}
    for key, t in header.items():
        if key == "__metadata__":
            continue
        dtype = {"F32": "<f4", "I32": "<i4"}[t["dtype"]]
        a, b = t["data_offsets"]
        out[key] = np.frombuffer(data[a:b], dtype=dtype).reshape(t["shape"])
    meta = json.loads(header["__metadata__"]["ref_features"])
    return out, meta


def features_of(method, image_path: Path, args, name):
    """keypoints N x 2, descriptors N x D (unit rows), scores N, (width, height)."""
    if method == "ours":
        files = sorted(Path(args.ours_features).glob(f"{name}.*.safetensors"))
        if len(files) != 1:
            sys.exit(f"{args.ours_features}: expected one feature file for {name}, found {len(files)}")
        t, meta = read_ours(files[0])
        return t["keypoints"][:, :2], t["descriptors"], t["scores"], (meta["width"], meta["height"])
    bgr = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if bgr is None:
        sys.exit(f"cannot read {image_path}")
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    h, w = gray.shape
    if method == "sift":
        det = cv2.SIFT_create(nfeatures=args.nfeatures)
    else:
        det = cv2.ORB_create(nfeatures=args.nfeatures)
    kps, desc = det.detectAndCompute(gray, None)
    if desc is None or len(kps) == 0:
        dim = 128 if method == "sift" else 256
        return np.zeros((0, 2), np.float32), np.zeros((0, dim), np.float32), np.zeros(0, np.float32), (w, h)
    if method == "orb":
        desc = (np.unpackbits(desc, axis=1).astype(np.float32) * 2.0 - 1.0) / 16.0
    desc = desc.astype(np.float32)
    desc /= np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-12)
    kp = np.array([k.pt for k in kps], np.float32)
    scores = np.array([k.response for k in kps], np.float32)
    return kp, desc, scores, (w, h)


def names_to_pair(name0, name1, separator="/"):
    """hloc.utils.parsers.names_to_pair."""
    return separator.join((name0.replace("/", "-"), name1.replace("/", "-")))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--bin", required=True, help="the ref-dataset binary")
    ap.add_argument("--work", required=True, type=Path, help="folder for features.h5, matches.h5, pairs, results")
    ap.add_argument("--method", choices=["sift", "orb", "ours"], default="sift")
    ap.add_argument("--ours-features", help="with --method ours: the folder `extract --dataset --out` wrote")
    ap.add_argument("--nfeatures", type=int, default=2048)
    ap.add_argument("--matches", action="store_true", help="also write matches.h5 (OpenCV mutual NN)")
    ap.add_argument("--as-half", action="store_true", help="store floats as float16, as hloc does by default")
    ap.add_argument("eval_args", nargs="*", help="after --: more `ref-dataset eval` arguments")
    args = ap.parse_args()
    if args.method == "ours" and not args.ours_features:
        sys.exit("--method ours needs --ours-features")
    args.work.mkdir(parents=True, exist_ok=True)
    fdtype = np.float16 if args.as_half else np.float32

    feats = {}
    features_h5 = args.work / "features.h5"
    with h5py.File(features_h5, "w", libver="latest") as fd:
        for name in dataset_images(args.dataset):
            kp, desc, scores, size = features_of(args.method, args.dataset / name, args, name)
            feats[name] = desc
            grp = fd.create_group(name)
            grp.create_dataset("keypoints", data=kp.astype(fdtype))
            grp.create_dataset("descriptors", data=desc.T.astype(fdtype))  # D x N, as hloc
            grp.create_dataset("scores", data=scores.astype(fdtype))
            grp.create_dataset("image_size", data=np.array(size))
    cmd = [args.bin, "eval", "--dataset", str(args.dataset), "--out", str(args.work / "results"),
           "--features", str(features_h5)]

    matches_h5 = None
    if args.matches:
        pairs_dir = args.work / "pairs"
        subprocess.run([args.bin, "export", "pairs", "--dataset", str(args.dataset), "--out", str(pairs_dir)],
                       check=True, stdout=subprocess.DEVNULL)
        pooled = [p for p in sorted(pairs_dir.glob("pairs-*.txt")) if p.stem.count("-") == 1]
        if len(pooled) != 1:
            sys.exit(f"{pairs_dir}: expected one pooled pair list, found {[p.name for p in pooled]}")
        matcher = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True)
        matches_h5 = args.work / "matches.h5"
        with h5py.File(matches_h5, "w", libver="latest") as fd:
            for line in pooled[0].read_text().splitlines():
                if not line.strip():
                    continue
                q, r = line.split()
                m0 = np.full(len(feats[q]), -1, np.int32)
                s0 = np.zeros(len(feats[q]), np.float32)
                if len(feats[q]) and len(feats[r]):
                    for m in matcher.match(feats[q], feats[r]):
                        m0[m.queryIdx] = m.trainIdx
                        s0[m.queryIdx] = 1.0 - m.distance * m.distance / 2.0  # cosine of unit vectors
                if len(feats[r]) < 32768:
                    m0 = m0.astype(np.int16)  # as hloc writes them
                grp = fd.create_group(names_to_pair(q, r))
                grp.create_dataset("matches0", data=m0)
                grp.create_dataset("matching_scores0", data=s0.astype(fdtype))
        cmd += ["--matches", str(matches_h5)]

    cmd += args.eval_args
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    print(done.stdout, end="")
    folder = "external-" + (matches_h5 or features_h5).stem
    print(json.dumps({"results": str(args.work / "results" / folder), "features": str(features_h5),
                      "matches": str(matches_h5) if matches_h5 else None}))


if __name__ == "__main__":
    main()
