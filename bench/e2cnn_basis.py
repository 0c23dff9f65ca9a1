#!/usr/bin/env python3
"""Compares ReF's C_N steerable bases (ours, from `dump_basis`) with e2cnn's own.

    cargo run --release -p ref-nets --example dump_basis -- /tmp/basis
    python3 bench/e2cnn_basis.py /tmp/basis      # needs torch and e2cnn==0.2.3

For every `c{N}_{trivial,regular}_K_D.txt` in the folder, builds e2cnn's `R2Conv` from that
field type to regular fields on C_N (`gspaces.Rot2dOnR2(N)`) with kernel K and dilation D (e2cnn's default basis settings,
as ReF's layers use) and prints the largest absolute difference of `sampled_basis`. Exits 1
when a shape differs or a difference exceeds --tol (default 1e-6: e2cnn rounds its float64
samples to float32 before normalising, we after; see crates/ref-nets/tests/steerable.rs).

    python3 bench/e2cnn_basis.py --write-golden crates/ref-nets/tests/data/e2cnn_cn_basis.json

writes the compact e2cnn reference that `crates/ref-nets/tests/steerable.rs` checks C4 and
C16 against without e2cnn installed: for each group order N in 4, 16, input type and dilation
of a 3x3 layer, e2cnn's basis shape and, per basis element, its squared norm and three
projections `sum_j basis[d].flat[j] * w_m[j]` with `w_m[j] = sin(0.37 j + 0.9 m + 0.1)`.
"""
import argparse
import pathlib
import sys

import numpy as np
from e2cnn import gspaces
from e2cnn import nn as enn


def e2cnn_basis(n, trivial, k, d):
    g = gspaces.Rot2dOnR2(N=n)
    inp = enn.FieldType(g, [g.trivial_repr] if trivial else [g.regular_repr])
    conv = enn.R2Conv(inp, enn.FieldType(g, [g.regular_repr]), kernel_size=k, dilation=d, padding=d * (k - 1) // 2)
    key = f"block_expansion_('{'irrep_0' if trivial else 'regular'}', 'regular')"
    return getattr(conv._basisexpansion, key).sampled_basis.numpy()


def write_golden(path):
    import json
    import e2cnn

    forms = []
    for n in (4, 16):
        for trivial in (True, False):
            for d in (1, 2, 4):
                b = e2cnn_basis(n, trivial, 3, d).astype(np.float64)
                flat = b.reshape(b.shape[0], -1)
                j = np.arange(flat.shape[1], dtype=np.float64)
                proj = [[float(x) for x in flat @ np.sin(0.37 * j + 0.9 * m + 0.1)] for m in range(3)]
                forms.append({
                    "group": n, "input": "trivial" if trivial else "regular", "kernel": 3, "dilation": d,
                    "shape": list(b.shape), "sq_norm": [float(x) for x in (flat ** 2).sum(1)], "projections": proj,
                })
    doc = {"source": f"e2cnn {e2cnn.__version__ if hasattr(e2cnn, '__version__') else '0.2.3'} R2Conv sampled_basis, "
                     "written by bench/e2cnn_basis.py --write-golden", "forms": forms}
    pathlib.Path(path).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {path}: {len(forms)} forms")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", nargs="?")
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--write-golden", metavar="PATH")
    args = ap.parse_args()
    if args.write_golden:
        write_golden(args.write_golden)
        return
    if not args.folder:
        sys.exit("give the dump_basis folder (or --write-golden PATH)")
    files = sorted(pathlib.Path(args.folder).glob("c*_*_*_*.txt"))
    if not files:
        sys.exit(f"{args.folder}: no dump_basis files")
    bad = 0
    for f in files:
        n, name, k, d = f.stem.split("_")
        n, k, d = int(n[1:]), int(k), int(d)
        theirs = e2cnn_basis(n, name == "trivial", k, d)
        head, values = f.read_text().split("\n", 1)
        ours = np.array(values.split(), dtype=np.float32).reshape([int(v) for v in head.split()])
        if ours.shape != theirs.shape:
            print(f"{f.name}: shape {ours.shape}, e2cnn {theirs.shape}")
            bad += 1
            continue
        err = float(np.abs(ours - theirs).max())
        print(f"{f.name}: {ours.shape[0]} basis filters, max abs diff {err:.2e}")
        bad += err > args.tol
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
