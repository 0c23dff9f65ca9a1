#!/usr/bin/env python3
"""Retrieval decisions of pydegensac itself on a benchmark run's own pairs.

Re-scores every (query, yaw) candidate set of an `eval` run with the real pydegensac 0.3.0:
the run's cached features, mutual nearest neighbours by dot product as `ref-match` computes them
(ties to the lower index), then
    pydegensac.findHomography(query_xy, reference_xy, threshold, confidence, max_iters, seed=seed)
and the reference with the most inliers retrieved (ties to the lower image index, as `eval`
ranks). Compares with the run's `recall.json` (made with `eval --verifier pydegensac` for a
like-for-like check, or any other verifier), and optionally with a second run's recall.json
(`--other`, e.g. the default `lo_ransac`) to count how many retrievals the verifier changes.

Usage:
    python3 bench/pydegensac_decisions.py --results results/default/sift \
        [--other results/lo/sift] [--max-queries N] [--json OUT]

The feature cache is read from the run's `run.json` (or `--cache DIR`, the folder holding the
method's `<fingerprint>/*.safetensors`). Needs numpy and pydegensac==0.3.0.
"""

import argparse
import glob
import json
import os
import struct
import sys
import time


def read_features(path):
    import numpy as np

    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        data = f.read()
    meta = json.loads(header["__metadata__"]["ref_features"])

    def tensor(name):
        t = header[name]
        a, b = t["data_offsets"]
        return np.frombuffer(data[a:b], dtype={"F32": np.float32, "I32": np.int32}[t["dtype"]]).reshape(t["shape"])

    kp = tensor("keypoints")
    return meta["image"], np.ascontiguousarray(kp[:, :2], dtype=np.float64), tensor("descriptors")


def mnn(q, r):
    import numpy as np

    if len(q) == 0 or len(r) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    s = q @ r.T
    best_r = np.argmax(s, axis=1)  # first maximum: the lower index
    best_q = np.argmax(s, axis=0)
    i = np.arange(len(q))
    keep = best_q[best_r] == i
    return i[keep], best_r[keep]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", required=True, help="a method's results folder (recall.json)")
    ap.add_argument("--other", help="another run's results folder of the same method, to compare decisions")
    ap.add_argument("--cache", help="the method's cache folder (default: from the run)")
    ap.add_argument("--max-queries", type=int)
    ap.add_argument("--json", help="write the per-decision comparison here")
    a = ap.parse_args()
    import numpy as np
    import pydegensac

    recall = json.load(open(os.path.join(a.results, "recall.json")))
    cfg = recall["config"]["ransac"]
    th, conf, iters, seed = cfg["threshold_px"], cfg["confidence"], cfg["max_iterations"], cfg["seed"]
    cache = a.cache
    if cache is None:
        results_root = os.path.dirname(os.path.abspath(a.results))
        cache = os.path.join(results_root, "cache", recall["method"])
    files = glob.glob(os.path.join(cache, "**", "*.safetensors"), recursive=True)
    if not files:
        print(f"no feature files under {cache} (give --cache)", file=sys.stderr)
        return 2
    feats = {}
    for f in files:
        image, xy, desc = read_features(f)
        feats[image] = (xy, desc)
    qtraj, rtraj = recall["query_trajectory"], recall["reference_trajectory"]

    def index_of(path):
        return int(os.path.splitext(os.path.basename(path))[0])

    by_camera = {}
    for p in feats:
        parts = p.split("/")
        if parts[0] == rtraj:
            by_camera.setdefault(parts[1], []).append(p)
    for v in by_camera.values():
        v.sort(key=index_of)
    queries = {index_of(p): p for p in feats if p.split("/")[0] == qtraj}

    other = None
    if a.other:
        o = json.load(open(os.path.join(a.other, "recall.json")))
        other = {(r["query_index"], r["yaw_deg"]): r["top"][0] if r["top"] else None for r in o["retrievals"]}

    retrievals = recall["retrievals"]
    if a.max_queries:
        keep = sorted({r["query_index"] for r in retrievals})[: a.max_queries]
        retrievals = [r for r in retrievals if r["query_index"] in keep]
    rows, same, pairs, pair_same, changed = [], 0, 0, 0, 0
    start = time.time()
    for k, r in enumerate(retrievals):
        q_xy, q_desc = feats[queries[r["query_index"]]]
        camera = r["top"][0][0]
        counts = []
        for p in by_camera[camera]:
            r_xy, r_desc = feats[p]
            i, j = mnn(q_desc, r_desc)
            n = 0
            if len(i) >= 4:
                h, mask = pydegensac.findHomography(q_xy[i], r_xy[j], th, conf, iters, seed=seed)
                n = int(np.count_nonzero(mask)) if np.any(h != 0) else 0
            counts.append((n, index_of(p)))
        best = sorted(counts, key=lambda c: (-c[0], c[1]))[0]
        ours = r["top"][0]
        agree = best[1] == ours[1]
        same += agree
        theirs = dict((idx, n) for n, idx in counts)
        for cam, idx, n in r["top"]:
            pairs += 1
            pair_same += theirs.get(idx) == n
        row = {
            "query_index": r["query_index"],
            "yaw_deg": r["yaw_deg"],
            "ours": ours,
            "pydegensac": [camera, best[1], best[0]],
            "agree": agree,
        }
        if other is not None:
            o = other.get((r["query_index"], r["yaw_deg"]))
            row["other"] = o
            changed += o is None or o[1] != ours[1]
        rows.append(row)
        print(
            f"[{k + 1}/{len(retrievals)}] query {r['query_index']} yaw {r['yaw_deg']}: ours {ours[1]} ({ours[2]}), "
            f"pydegensac {best[1]} ({best[0]}){'' if agree else '  DIFFERENT'}  {time.time() - start:.0f} s",
            file=sys.stderr,
        )
    summary = {
        "pydegensac": "0.3.0",
        "decisions": len(rows),
        "decisions_agreeing": same,
        "top10_pairs": pairs,
        "top10_pairs_same_inliers": pair_same,
        "seconds": round(time.time() - start, 1),
    }
    if other is not None:
        summary["retrievals_changed_vs_other"] = changed
    print(json.dumps(summary))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"summary": summary, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
