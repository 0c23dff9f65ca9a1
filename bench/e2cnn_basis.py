#!/usr/bin/env python3
"""Compares ReF's C8 steerable bases (ours, from `dump_basis`) with e2cnn's own.

    cargo run --release -p ref-nets --example dump_basis -- /tmp/basis
    python3 bench/e2cnn_basis.py /tmp/basis      # needs torch and e2cnn==0.2.3

For every `{trivial,regular}_K_D.txt` in the folder, builds e2cnn's `R2Conv` from that field
type to regular fields on C8 with kernel K and dilation D (e2cnn's default basis settings,
as ReF's layers use) and prints the largest absolute difference of `sampled_basis`. Exits 1
when a shape differs or a difference exceeds --tol (default 1e-6: e2cnn rounds its float64
samples to float32 before normalising, we after; see crates/ref-nets/tests/steerable.rs).
"""
import argparse
import pathlib
import sys

import numpy as np
from e2cnn import gspaces
from e2cnn import nn as enn


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--tol", type=float, default=1e-6)
    args = ap.parse_args()
    g = gspaces.Rot2dOnR2(N=8)
    files = sorted(pathlib.Path(args.folder).glob("*_*_*.txt"))
    if not files:
        sys.exit(f"{args.folder}: no dump_basis files")
    bad = 0
    for f in files:
        name, k, d = f.stem.split("_")
        k, d = int(k), int(d)
        inp = enn.FieldType(g, [g.trivial_repr] if name == "trivial" else [g.regular_repr])
        conv = enn.R2Conv(inp, enn.FieldType(g, [g.regular_repr]), kernel_size=k, dilation=d, padding=d * (k - 1) // 2)
        key = f"block_expansion_('{'irrep_0' if name == 'trivial' else 'regular'}', 'regular')"
        theirs = getattr(conv._basisexpansion, key).sampled_basis.numpy()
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
