#!/usr/bin/env python3
"""OpenCV peer for the per-pair matching + RANSAC benchmark of ref-match.

Usage (normally run by the Rust driver, which writes FILE and interleaves the two sides):
    cargo run --release -p ref-match --example pair_bench -- [--python PY] [--threads 2] ...
    PY bench/opencv_match.py --peer FILE [--repeats 5] [--threads 2]

FILE holds one JSON header line {"params": {...}, "arrays": [{"name", "dtype", "shape"}, ...]}
and then the arrays as raw little-endian values, in order: `query`, `train` (float32
descriptors, n x d and m x d), `kp_query`, `kp_train` (float32 keypoints, n x 2 and m x 2).
params: `threshold` (px), `max_iters`, `confidence`.

Timed, per repeat, for the one image pair, each part separately: cv2.BFMatcher(cv2.NORM_L2,
crossCheck=True).match (`bf_s`), gathering the matched keypoints into two arrays (`gather_s`,
Python iterating over the DMatch list), and cv2.findHomography(src, dst, cv2.RANSAC, threshold,
maxIters=max_iters, confidence=confidence) (`ransac_s`): what ref-match's
mutual_nearest_neighbours + correspondences + verify do. `times_s` is their sum. One untimed
warm-up repeat first.
`--threads N` calls cv2.setNumThreads(N) (BFMatcher's batchDistance is parallel).

Prints one JSON object on stdout: cv2 version, threads, repeats, bf_s, gather_s, ransac_s and
times_s (one value per repeat each), median_s (of times_s), matches and inliers (of the last
repeat).
"""

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "helpers"))
from opencv_match import read_peer_file  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--peer", required=True, metavar="FILE", help="the pair written by the Rust driver")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads (default: OpenCV's own)")
    args = ap.parse_args()

    import cv2
    import numpy as np

    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    params, arrays = read_peer_file(args.peer)
    query = np.ascontiguousarray(arrays["query"], dtype=np.float32)
    train = np.ascontiguousarray(arrays["train"], dtype=np.float32)
    kq = np.ascontiguousarray(arrays["kp_query"], dtype=np.float32)
    kt = np.ascontiguousarray(arrays["kp_train"], dtype=np.float32)
    bf = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True)

    def one_pair():
        t0 = time.perf_counter()
        matches = bf.match(query, train)
        t1 = time.perf_counter()
        qi = np.fromiter((m.queryIdx for m in matches), dtype=np.intp, count=len(matches))
        ti = np.fromiter((m.trainIdx for m in matches), dtype=np.intp, count=len(matches))
        src, dst = kq[qi], kt[ti]
        t2 = time.perf_counter()
        h, mask = cv2.findHomography(
            src, dst, cv2.RANSAC, params["threshold"], maxIters=params["max_iters"], confidence=params["confidence"]
        )
        t3 = time.perf_counter()
        return (t1 - t0, t2 - t1, t3 - t2), len(matches), 0 if mask is None else int(mask.sum())

    one_pair()
    parts = []
    for _ in range(args.repeats):
        part, matches, inliers = one_pair()
        parts.append(part)
    print(
        json.dumps(
            {
                "cv2": cv2.__version__,
                "threads": cv2.getNumThreads(),
                "repeats": args.repeats,
                "bf_s": [p[0] for p in parts],
                "gather_s": [p[1] for p in parts],
                "ransac_s": [p[2] for p in parts],
                "times_s": [sum(p) for p in parts],
                "median_s": statistics.median(sum(p) for p in parts),
                "matches": matches,
                "inliers": inliers,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
