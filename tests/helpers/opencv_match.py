#!/usr/bin/env python3
"""OpenCV's answers for the ref-match peer tests (crates/ref-match/tests/opencv.rs).

Usage:
    python3 tests/helpers/opencv_match.py homography IN OUT.json
    python3 tests/helpers/opencv_match.py bf IN OUT.json

IN is the file the Rust test writes: one JSON header line
    {"params": {...}, "arrays": [{"name": "src0", "dtype": "<f8", "shape": [n, 2]}, ...]}
followed by each array's values as raw little-endian numbers, in the listed order.

homography: for each set k, arrays src<k> and dst<k> (n x 2); runs
    cv2.findHomography(src, dst, cv2.RANSAC, params.threshold, maxIters=params.max_iters,
                       confidence=params.confidence)
and writes {"cv2": version, "sets": [{"H": [9 values, row-major] or null, "mask": [0/1, ...]}]}.

bf: arrays query (n x d) and train (m x d), float32; runs
    cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(query, train)
and writes {"cv2": version, "matches": [[queryIdx, trainIdx, distance], ...]} sorted by queryIdx.

Exits 0 on success, 2 for bad usage or a missing numpy/cv2.
"""

import json
import sys


def read_peer_file(path):
    import numpy as np

    with open(path, "rb") as f:
        header = json.loads(f.readline())
        arrays = {}
        for a in header["arrays"]:
            dtype = np.dtype(a["dtype"])
            count = a["shape"][0] * a["shape"][1]
            data = np.frombuffer(f.read(count * dtype.itemsize), dtype=dtype, count=count)
            arrays[a["name"]] = data.reshape(a["shape"])
    return header["params"], arrays


def main():
    if len(sys.argv) != 4 or sys.argv[1] not in ("homography", "bf"):
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import cv2
        import numpy as np
    except ImportError as e:
        print(f"needs numpy and opencv-python-headless: {e}", file=sys.stderr)
        return 2
    params, arrays = read_peer_file(sys.argv[2])
    out = {"cv2": cv2.__version__}
    if sys.argv[1] == "homography":
        sets = []
        for k in range(params["sets"]):
            src = arrays[f"src{k}"].astype(np.float64)
            dst = arrays[f"dst{k}"].astype(np.float64)
            h, mask = cv2.findHomography(
                src,
                dst,
                cv2.RANSAC,
                params["threshold"],
                maxIters=params["max_iters"],
                confidence=params["confidence"],
            )
            if h is None:
                sets.append({"H": None, "mask": [0] * len(src)})
            else:
                sets.append({"H": h.reshape(-1).tolist(), "mask": [int(v) for v in mask.reshape(-1)]})
        out["sets"] = sets
    else:
        query = np.ascontiguousarray(arrays["query"], dtype=np.float32)
        train = np.ascontiguousarray(arrays["train"], dtype=np.float32)
        matches = cv2.BFMatcher(cv2.NORM_L2, crossCheck=True).match(query, train)
        out["matches"] = sorted([m.queryIdx, m.trainIdx, float(m.distance)] for m in matches)
    with open(sys.argv[3], "w") as f:
        json.dump(out, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
