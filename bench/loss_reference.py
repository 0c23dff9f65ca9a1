#!/usr/bin/env python3
"""Reference values of R2D2's training losses, computed with PyTorch from a transcription of
naver/r2d2 (nets/sampler.py NghSampler2, nets/ap_loss.py APLoss, nets/reliability_loss.py,
nets/repeatability_loss.py CosimLoss / PeakyLoss), for ref-train's loss test.

Writes crates/ref-train/tests/fixtures/r2d2_loss.json: the three loss terms and, for every input,
its gradient's L2 norm, its dot products with three fixed patterns and a few entries.

The inputs are closed-form (sin/cos of the indices in float64, cast to float32) so the Rust
test rebuilds them exactly. Queries and distractors use regular grids (subq = 4, subd_neg = 8)
so no random numbers are involved. One deliberate choice: R2D2 was written for PyTorch 1.1,
whose grid_sample behaved as align_corners=True; the transcription passes align_corners=True
explicitly (recent PyTorch defaults to False, which shifts R2D2's warp by up to half a pixel).

    python3 bench/loss_reference.py   # needs torch (CPU is enough) and numpy
"""
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

B, C, H, W = 2, 8, 48, 52
NGH, SUBQ, SUBD, POS_D, NEG_D, BORDER, SUBD_NEG, NQ, BASE, N = 7, 4, 1, 3, 5, 16, 8, 20, 0.5, 16


def field(shape, f):
    idx = np.indices(shape, dtype=np.float64)
    return f(*idx).astype(np.float32)


def inputs():
    d1 = field((B, C, H, W), lambda b, c, y, x: np.sin(0.37 * x + 0.23 * y + 1.1 * c + 0.5 * b)
               + 0.3 * np.cos(0.011 * x * y + c))
    d2 = field((B, C, H, W), lambda b, c, y, x: np.sin(0.37 * (x - 2.3) + 0.23 * (y + 1.7) + 1.1 * c + 0.5 * b)
               + 0.3 * np.cos(0.011 * (x - 2.3) * (y + 1.7) + c) + 0.1 * np.sin(1.3 * x + 0.7 * y + c))
    r1 = field((B, 1, H, W), lambda b, c, y, x: 0.5 + 0.4 * np.sin(0.21 * x + 0.17 * y + b))
    r2 = field((B, 1, H, W), lambda b, c, y, x: 0.5 + 0.4 * np.cos(0.19 * x - 0.13 * y + 2 * b))
    s1 = field((B, 1, H, W), lambda b, c, y, x: 0.5 + 0.45 * np.sin(0.31 * x - 0.19 * y + 0.7 * b) * np.cos(0.13 * y))
    s2 = field((B, 1, H, W), lambda b, c, y, x: 0.5 + 0.45 * np.cos(0.29 * x + 0.23 * y - 0.4 * b) * np.sin(0.17 * x + 1))
    fx = field((B, H, W), lambda b, y, x: x + np.where(b == 0, 2.3, 9.6) + 0.05 * (y - 24))
    fy = field((B, H, W), lambda b, y, x: y + np.where(b == 0, -1.7, 4.2) + 0.03 * (x - 26))
    flow = np.stack([fx, fy], axis=1)  # B x 2 x H x W
    # No correspondence: a band of image 1's second pair and one query pixel of the first.
    flow[1, :, 30:34, :] = np.nan
    flow[0, :, 20, 20] = np.nan
    return d1, d2, r1, r2, s1, s2, flow


def patterns(shape):
    """Three fixed patterns to project gradients on."""
    n = int(np.prod(shape))
    i = np.arange(n, dtype=np.float64)
    return [np.sin(0.7 * i + k).reshape(shape).astype(np.float32) for k in range(3)]


class APLoss(nn.Module):
    def __init__(self, nq=25, min=0, max=1):
        super().__init__()
        self.nq = nq
        gap = max - min
        self.quantizer = q = nn.Conv1d(1, 2 * nq, kernel_size=1, bias=True)
        a = (nq - 1) / gap
        q.weight.data[:nq] = -a
        q.bias.data[:nq] = torch.from_numpy(a * min + np.arange(nq, 0, -1))
        q.weight.data[nq:] = a
        q.bias.data[nq:] = torch.from_numpy(np.arange(2 - nq, 2, 1) - a * min)
        q.weight.data[0] = q.weight.data[-1] = 0
        q.bias.data[0] = q.bias.data[-1] = 1

    def forward(self, x, label):
        N, M = x.shape
        q = self.quantizer(x.unsqueeze(1))
        q = torch.min(q[:, :self.nq], q[:, self.nq:]).clamp(min=0)
        nbs = q.sum(dim=-1)
        rec = (q * label.view(N, 1, M).float()).sum(dim=-1)
        prec = rec.cumsum(dim=-1) / (1e-16 + nbs.cumsum(dim=-1))
        rec = rec / rec.sum(dim=-1).unsqueeze(1)
        return (prec * rec).sum(dim=-1)


class NghSampler2(nn.Module):
    def __init__(self, ngh, subq, subd, pos_d, neg_d, border, maxpool_pos, subd_neg):
        super().__init__()
        self.ngh, self.pos_d, self.neg_d = ngh, pos_d, neg_d
        self.sub_q, self.sub_d, self.sub_d_neg = subq, subd, subd_neg
        self.border, self.maxpool_pos = border, maxpool_pos
        pos, neg = [], []
        rad = (ngh // subd) * ngh
        for j in range(-rad, rad + 1, subd):
            for i in range(-rad, rad + 1, subd):
                d2 = i * i + j * j
                if d2 <= pos_d ** 2:
                    pos.append((i, j))
                elif neg_d ** 2 <= d2 <= ngh ** 2:
                    neg.append((i, j))
        self.pos_offsets = torch.LongTensor(pos).view(-1, 2).t()
        self.neg_offsets = torch.LongTensor(neg).view(-1, 2).t()

    def gen_grid(self, step, aflow):
        B, two, H, W = aflow.shape
        assert step > 0
        b1 = torch.arange(B)
        x1 = torch.arange(self.border, W - self.border, step)
        y1 = torch.arange(self.border, H - self.border, step)
        H1, W1 = len(y1), len(x1)
        x1 = x1[None, None, :].expand(B, H1, W1).reshape(-1)
        y1 = y1[None, :, None].expand(B, H1, W1).reshape(-1)
        b1 = b1[:, None, None].expand(B, H1, W1).reshape(-1)
        return b1, y1, x1, (B, H1, W1)

    def forward(self, feats, confs, aflow):
        B, two, H, W = aflow.shape
        feat1, conf1 = feats[0], confs[0]
        feat2, conf2 = feats[1], confs[1]
        b1, y1, x1, shape = self.gen_grid(self.sub_q, aflow)
        feat1 = feat1[b1, :, y1, x1]
        qconf = conf1[b1, :, y1, x1].view(shape)
        b2 = b1
        xy2 = (aflow[b1, :, y1, x1] + 0.5).long().t()
        mask = ((0 <= xy2[0]) * (0 <= xy2[1]) * (xy2[0] < W) * (xy2[1] < H)).view(shape)

        def clamp(xy):
            torch.clamp(xy[0], 0, W - 1, out=xy[0])
            torch.clamp(xy[1], 0, H - 1, out=xy[1])
            return xy

        xy2p = clamp(xy2[:, None, :] + self.pos_offsets[:, :, None])
        pscores = (feat1[None, :, :] * feat2[b2, :, xy2p[1], xy2p[0]]).sum(dim=-1).t()
        if self.maxpool_pos:
            pscores, pos = pscores.max(dim=1, keepdim=True)
            sel = clamp(xy2 + self.pos_offsets[:, pos.view(-1)])
            qconf = (qconf + conf2[b2, :, sel[1], sel[0]].view(shape)) / 2
        xy2n = clamp(xy2[:, None, :] + self.neg_offsets[:, :, None])
        nscores = (feat1[None, :, :] * feat2[b2, :, xy2n[1], xy2n[0]]).sum(dim=-1).t()
        b3, y3, x3, _ = self.gen_grid(self.sub_d_neg, aflow)
        distractors = feat2[b3, :, y3, x3]
        dscores = torch.matmul(feat1, distractors.t())
        dis2 = (x3 - xy2[0][:, None]) ** 2 + (y3 - xy2[1][:, None]) ** 2
        dis2 += (b3 != b2[:, None]).long() * self.neg_d ** 2
        dscores[dis2 < self.neg_d ** 2] = 0
        scores = torch.cat((pscores, nscores, dscores), dim=1)
        gt = scores.new_zeros(scores.shape, dtype=torch.uint8)
        gt[:, :pscores.shape[1]] = 1
        return scores, gt, mask, qconf


def reliability_loss(sampler, descs, rels, aflow):
    scores, gt, msk, qconf = sampler(descs, rels, aflow)
    n = qconf.numel()
    scores, gt = scores.view(n, -1), gt.view(n, -1)
    ap = APLoss(NQ, 0, 1)(scores, gt).view(msk.shape)
    pixel = 1 - ap * qconf - (1 - qconf) * BASE
    return pixel[msk].mean()


def aflow_to_grid(aflow):
    H, W = aflow.shape[2:]
    grid = aflow.permute(0, 2, 3, 1).clone()
    grid[:, :, :, 0] *= 2 / (W - 1)
    grid[:, :, :, 1] *= 2 / (H - 1)
    grid -= 1
    grid[torch.isnan(grid)] = 9e9
    return grid


def cosim_loss(s1, s2, aflow):
    unfold = nn.Unfold(N, padding=0, stride=N // 2)
    grid = aflow_to_grid(aflow)
    s2 = F.grid_sample(s2, grid, mode='bilinear', padding_mode='border', align_corners=True)
    p1 = F.normalize(unfold(s1).transpose(1, 2), p=2, dim=2)
    p2 = F.normalize(unfold(s2).transpose(1, 2), p=2, dim=2)
    return 1 - (p1 * p2).sum(dim=2).mean()


def peaky_loss(s1, s2):
    pre = nn.AvgPool2d(3, stride=1, padding=1)
    mx = nn.MaxPool2d(N + 1, stride=1, padding=N // 2)
    av = nn.AvgPool2d(N + 1, stride=1, padding=N // 2)

    def one(s):
        s = pre(s)
        return 1 - (mx(s) - av(s)).mean()

    return (one(s1) + one(s2)) / 2


def main():
    torch.set_default_dtype(torch.float32)
    d1, d2, r1, r2, s1, s2, flow = inputs()
    t = {k: torch.from_numpy(v).requires_grad_(True) for k, v in
         dict(desc1=d1, desc2=d2, rel1=r1, rel2=r2, rep1=s1, rep2=s2).items()}
    aflow = torch.from_numpy(flow)
    n1 = F.normalize(t['desc1'], p=2, dim=1, eps=1e-12)
    n2 = F.normalize(t['desc2'], p=2, dim=1, eps=1e-12)
    sampler = NghSampler2(NGH, SUBQ, SUBD, POS_D, NEG_D, BORDER, True, SUBD_NEG)
    rel = reliability_loss(sampler, (n1, n2), (t['rel1'], t['rel2']), aflow)
    cos = cosim_loss(t['rep1'], t['rep2'], aflow)
    pk = peaky_loss(t['rep1'], t['rep2'])
    total = rel + cos + pk
    total.backward()
    grads = {}
    for k, v in t.items():
        g = v.grad.detach().numpy().astype(np.float64)
        pats = patterns(g.shape)
        flat = g.reshape(-1)
        picks = [int(i) for i in np.linspace(0, flat.size - 1, 7).round()] + [int(np.argmax(np.abs(flat)))]
        grads[k] = {
            'norm': float(np.sqrt((g * g).sum())),
            'dots': [float((g * p.astype(np.float64)).sum()) for p in pats],
            'entries': [[i, float(flat[i])] for i in picks],
        }
    out = {
        'generator': 'bench/loss_reference.py',
        'torch': torch.__version__,
        'shape': [B, C, H, W],
        'sampler': dict(ngh=NGH, subq=SUBQ, subd=SUBD, pos_d=POS_D, neg_d=NEG_D, border=BORDER,
                        subd_neg=SUBD_NEG, maxpool_pos=True),
        'nq': NQ, 'base': BASE, 'patch': N,
        'reliability': float(rel), 'cosim': float(cos), 'peaky': float(pk), 'total': float(total),
        'valid_queries': int(sampler(( n1.detach(), n2.detach()), (t['rel1'].detach(), t['rel2'].detach()), aflow)[2].sum()),
        'grads': grads,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'crates', 'ref-train', 'tests',
                        'fixtures', 'r2d2_loss.json')
    with open(path, 'w') as f:
        json.dump(out, f, indent=1)
        f.write('\n')
    print(f"reliability {rel.item():.6f} cosim {cos.item():.6f} peaky {pk.item():.6f} -> {os.path.normpath(path)}")


if __name__ == '__main__':
    sys.exit(main())
