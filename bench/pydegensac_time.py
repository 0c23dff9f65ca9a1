#!/usr/bin/env python3
"""pydegensac 0.3.0 on the points `ransac_bench` dumps, timed like it (median wall per call).

    RANSAC_BENCH_DUMP=/tmp/pts.json cargo run --release -p ref-match --example ransac_bench -- \
        --verifier pydegensac --repeats 40
    python3 bench/pydegensac_time.py /tmp/pts.json [--repeats 40] [--seed 0]

Same settings as the benchmark (8 px, 0.99, 10,000 iterations, seed 0 like `RansacConfig`'s).
"""

import argparse
import json
import time

import numpy as np
import pydegensac


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("points")
    ap.add_argument("--repeats", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    d = json.load(open(a.points))
    src, dst = np.array(d["a"], dtype=np.float64), np.array(d["b"], dtype=np.float64)
    times = []
    for k in range(a.repeats + 1):
        t0 = time.perf_counter()
        h, mask = pydegensac.findHomography(src, dst, 8.0, 0.99, 10000, seed=a.seed)
        t1 = time.perf_counter()
        if k:
            times.append(t1 - t0)
    times.sort()
    print(f"pydegensac 0.3.0, {len(src)} correspondences, {a.repeats} repeats: median wall "
          f"{times[len(times) // 2] * 1e3:.3f} ms; {int(mask.sum())} inliers")


if __name__ == "__main__":
    main()
