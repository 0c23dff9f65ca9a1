#!/usr/bin/env python3
"""PyTorch peer of one `ref-dataset train` step, on the same pairs.

Times one optimisation step of each network of `ref-dataset train` in PyTorch, on the batch
`cargo run --release -p ref-train --example step_probe -- ARCH --dump DIR` writes (the first
`batch` pairs of the training stream: `DIR/<i:06>.a.png`, `.b.png`, `.flow.npy`):

- rord-style: R2D2's `Quad_L2Net_ConfCFS(mchan=2)` (naver/r2d2 `nets/patchnet.py`, transcribed
  below: dilated convolutions, BatchNorm without affine parameters, heads on the squared raw
  output);
- ref: the C8-steerable network of ../shared/golden/ref_c8 built with e2cnn (regular fields
  4, 4, 8, 8, 32, dilations 1, 1, 2, 2, 4, InnerBatchNorm, ReLU, group max-pool, heads on the
  squared normalised descriptors); R2Conv expands its filters from the basis coefficients in
  every training-mode forward, as ours does;

with R2D2's training loss (`bench/loss_reference.py`'s transcription, the sampler on R2D2's
random query grid `subq = -8`) and Adam (lr 5e-4, weight decay 5e-4). Prints, per network, the
median over `--rounds` (after one warm-up) of forward, loss, backward and the whole step.

    python3 bench/train_step_peer.py --pairs DIR --arch rord-style --threads 2
    # needs torch, numpy, pillow; e2cnn for --arch ref
"""
import argparse
import os
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import loss_reference as lr  # noqa: E402

MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


def softmax_conf(ux):
    if ux.shape[1] == 1:
        x = F.softplus(ux)
        return x / (1 + x)
    return F.softmax(ux, dim=1)[:, 1:2]


class QuadL2NetConfCFS(nn.Module):
    """naver/r2d2 `Quad_L2Net_ConfCFS(mchan, dim)` with `dilated=True`, `bn_affine=False`."""

    def __init__(self, mchan=2, dim=128):
        super().__init__()
        self.ops = nn.ModuleList()
        self.cur, self.dilation = 3, 1

        def add(outd, k=3, stride=1, bn=True, relu=True):
            d = self.dilation
            self.ops.append(nn.Conv2d(self.cur, outd, kernel_size=k, padding=((k - 1) * d) // 2, dilation=d))
            self.dilation *= stride
            if bn:
                self.ops.append(nn.BatchNorm2d(outd, affine=False))
            if relu:
                self.ops.append(nn.ReLU(inplace=True))
            self.cur = outd

        add(8 * mchan)
        add(8 * mchan)
        add(16 * mchan, stride=2)
        add(16 * mchan)
        add(32 * mchan, stride=2)
        add(32 * mchan)
        add(32 * mchan, k=2, stride=2, relu=False)
        add(32 * mchan, k=2, stride=2)
        add(dim, k=2, stride=2, bn=False, relu=False)
        self.clf = nn.Conv2d(dim, 2, kernel_size=1)
        self.sal = nn.Conv2d(dim, 1, kernel_size=1)

    def forward(self, x):
        for op in self.ops:
            x = op(x)
        return F.normalize(x, p=2, dim=1), softmax_conf(self.clf(x ** 2)), softmax_conf(self.sal(x ** 2))


def ref_net(fields=(4, 4, 8, 8, 32), dilations=(1, 1, 2, 2, 4)):
    from e2cnn import gspaces
    from e2cnn import nn as enn

    gs = gspaces.Rot2dOnR2(N=8)
    ftype = enn.FieldType(gs, 3 * [gs.trivial_repr])
    inp = ftype
    blocks = []
    for f, d in zip(fields, dilations):
        out = enn.FieldType(gs, f * [gs.regular_repr])
        blocks += [enn.R2Conv(ftype, out, kernel_size=3, padding=d, dilation=d, bias=True),
                   enn.InnerBatchNorm(out), enn.ReLU(out, inplace=True)]
        ftype = out

    class RefNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.inp = inp
            self.body = enn.SequentialModule(*blocks)
            self.pool = enn.GroupPooling(ftype)
            self.clf = nn.Conv2d(fields[-1], 2, kernel_size=1)
            self.sal = nn.Conv2d(fields[-1], 1, kernel_size=1)

        def forward(self, x):
            y = self.pool(self.body(enn.GeometricTensor(x, self.inp))).tensor
            desc = F.normalize(y, p=2, dim=1)
            return desc, softmax_conf(self.clf(desc ** 2)), softmax_conf(self.sal(desc ** 2))

    return RefNet()


class RandomGridSampler(lr.NghSampler2):
    """NghSampler2 with R2D2's random query grid for a negative `subq` (its `gen_grid`)."""

    def gen_grid(self, step, aflow):
        if step > 0:
            return super().gen_grid(step, aflow)
        B, _, H, W = aflow.shape
        n = (H - 2 * self.border) * (W - 2 * self.border) // step ** 2
        x1 = torch.randint(self.border, W - self.border, (n,))
        y1 = torch.randint(self.border, H - self.border, (n,))
        b1 = torch.arange(B)[:, None].expand(B, n).reshape(-1)
        return b1, y1[None, :].expand(B, n).reshape(-1), x1[None, :].expand(B, n).reshape(-1), (B, n)


def load_batch(folder, batch):
    imgs_a, imgs_b, flows = [], [], []
    for i in range(batch):
        stem = os.path.join(folder, f"{i:06d}")
        for name, dst in (("a", imgs_a), ("b", imgs_b)):
            rgb = np.asarray(Image.open(f"{stem}.{name}.png").convert("RGB"), dtype=np.float32) / 255.0
            dst.append(((rgb - MEAN) / STD).transpose(2, 0, 1))
        flows.append(np.load(f"{stem}.flow.npy").transpose(2, 0, 1))
    x = torch.from_numpy(np.stack(imgs_a + imgs_b)).contiguous()
    return x, torch.from_numpy(np.stack(flows)).contiguous()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", required=True, help="folder written by step_probe --dump")
    ap.add_argument("--arch", choices=["ref", "rord-style"], required=True)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    x, aflow = load_batch(a.pairs, a.batch)
    net = ref_net() if a.arch == "ref" else QuadL2NetConfCFS()
    net.train()
    params = sum(p.numel() for p in net.parameters() if p.requires_grad)
    opt = torch.optim.Adam(net.parameters(), lr=5e-4, weight_decay=5e-4)
    sampler = RandomGridSampler(ngh=7, subq=-8, subd=1, pos_d=3, neg_d=5, border=16, maxpool_pos=True, subd_neg=-8)
    b = a.batch
    times = {"forward": [], "loss": [], "backward": [], "step": []}
    for r in range(a.rounds + 1):
        t0 = time.perf_counter()
        desc, rel, rep = net(x)
        t1 = time.perf_counter()
        total = (lr.reliability_loss(sampler, (desc[:b], desc[b:]), (rel[:b], rel[b:]), aflow)
                 + lr.cosim_loss(rep[:b], rep[b:], aflow) + lr.peaky_loss(rep[:b], rep[b:]))
        t2 = time.perf_counter()
        opt.zero_grad()
        total.backward()
        t3 = time.perf_counter()
        opt.step()
        t4 = time.perf_counter()
        if r > 0:
            for k, v in (("forward", t1 - t0), ("loss", t2 - t1), ("backward", t3 - t2), ("step", t4 - t0)):
                times[k].append(v)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"pytorch {torch.__version__} {a.arch} ({params} parameters, {a.threads} threads, batch {b} pairs of "
          f"{x.shape[3]}x{x.shape[2]}): " + ", ".join(f"{k} {v:.2f} s" for k, v in med.items())
          + f" (median of {a.rounds}; loss {float(total):.4f})")


if __name__ == "__main__":
    sys.exit(main())
