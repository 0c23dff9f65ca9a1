#!/usr/bin/env python3
"""Digest of a recall.json for docs/results/: its SHA-256 and one line per retrieval
(query, yaw, top-1 camera and index, its inliers, rank of the first correct candidate), so a
reported table can be checked against the run that produced it without the full file.

    python3 bench/results_digest.py results/prior/ref/recall.json docs/results/NAME.tsv
"""
import hashlib
import json
import sys


def main(src: str, dst: str) -> None:
    raw = open(src, "rb").read()
    r = json.loads(raw)
    lines = [
        f"# {r['method']} on {r['dataset']} ({r['query_trajectory']} against {r['reference_trajectory']})",
        f"# recall.json sha256 {hashlib.sha256(raw).hexdigest()}",
        "query_index\tyaw_deg\ttop1_camera\ttop1_index\ttop1_inliers\tfirst_correct_rank",
    ]
    for x in r["retrievals"]:
        cam, idx, inl = x["top"][0] if x["top"] else ("-", "-", 0)
        rank = x["first_correct_rank"] if x["first_correct_rank"] is not None else "-"
        yaw = "pooled" if x["yaw_deg"] is None else f"{x['yaw_deg']:g}"
        lines.append(f"{x['query_index']}\t{yaw}\t{cam}\t{idx}\t{inl}\t{rank}")
    with open(dst, "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
