#!/usr/bin/env python3
"""pydegensac's answers for crates/ref-match/tests/pydegensac.rs.

Usage:
    python3 tests/helpers/pydegensac_verify.py IN OUT.json

IN is the peer file the Rust test writes (format: tests/helpers/opencv_match.py): params
{"sets": n, "threshold": px, "confidence": c, "max_iters": k, "seeds": [..]} and arrays
src<k>, dst<k> (n x 2, float64). For each set it runs
    pydegensac.findHomography(src, dst, threshold, confidence, max_iters, seed=seeds[k])
(error_type "sampson" and symmetric_error_check True: the defaults, as RoRD calls it) and writes
{"pydegensac": version, "sets": [{"H": [9 values, row-major] or null, "mask": [0/1, ...]}]}.

Exits 0 on success, 2 for bad usage or a missing numpy/pydegensac.
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from opencv_match import read_peer_file  # noqa: E402


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    try:
        import numpy as np
        import pydegensac
    except ImportError as e:
        print(f"needs numpy and pydegensac: {e}", file=sys.stderr)
        return 2
    params, arrays = read_peer_file(sys.argv[1])
    sets = []
    for k in range(params["sets"]):
        src = np.ascontiguousarray(arrays[f"src{k}"], dtype=np.float64)
        dst = np.ascontiguousarray(arrays[f"dst{k}"], dtype=np.float64)
        h, mask = pydegensac.findHomography(
            src, dst, params["threshold"], params["confidence"], params["max_iters"], seed=params["seeds"][k]
        )
        found = bool(np.any(h != 0))
        sets.append(
            {
                "H": [float(v) for v in np.asarray(h).reshape(-1)] if found else None,
                "mask": [int(bool(m)) for m in np.asarray(mask).reshape(-1)],
            }
        )
    version = getattr(pydegensac, "__version__", "0.3.0")
    with open(sys.argv[2], "w") as f:
        json.dump({"pydegensac": version, "sets": sets}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
