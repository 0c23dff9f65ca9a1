#!/usr/bin/env python3
"""PyTorch peer for `ref-dataset bench extract`: times the same networks on the same images.

R2D2: with `--r2d2-repo PATH` (a checkout of github.com/naver/r2d2) the official
`extract.load_network` and `extract.extract_multiscale` run unmodified. Without it, a plain
PyTorch transcription of `Quad_L2Net_ConfCFS` / `Fast_Quad_L2Net_ConfCFS` (the same nn.Conv2d,
BatchNorm2d and F.interpolate calls, written from ../shared/golden/r2d2/README.md) runs the same
extraction, so the timing is of the same PyTorch operators either way.
D2-Net / RoRD: VGG16 to conv4_3 with the test-time changes, hard detection and refinement as in
RoRD's lib/model_test.py. ReF: the plain exported-filter network (../shared/golden/ref_c8).

Usage (PyTorch from PyPI: `pip install torch==2.5.1 numpy pillow`):
  python bench/torch_extract.py --method r2d2 --weights W.pt [--single-scale] IMG... [--repeats 5]
Prints one JSON object like `ref-dataset bench extract --json`.
"""
import argparse, contextlib, json, os, re, statistics, sys, time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from PIL import Image

MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)


def r2d2_layers(net):
    m = re.match(r"\s*(Fast_)?Quad_L2Net_ConfCFS\((.*)\)\s*$", net)
    if not m:
        sys.exit(f"unsupported net {net!r}")
    fast, kw = bool(m.group(1)), dict(re.findall(r"(\w+)\s*=\s*(\w+)", m.group(2)))
    mc, dim, relu22 = int(kw.get("mchan", 4)), int(kw.get("dim", 128)), kw.get("relu22") == "True"
    plan = [(8 * mc, 3, 1, True, True, 1), (8 * mc, 3, 1, True, True, 1)]
    plan += [(16 * mc, 3, 1, True, True, 2)] if fast else [(16 * mc, 3, 2, True, True, 1)]
    plan += [(16 * mc, 3, 1, True, True, 1), (32 * mc, 3, 2, True, True, 1), (32 * mc, 3, 1, True, True, 1)]
    plan += [(32 * mc, 2, 2, True, relu22, 1)] * 2 + [(dim, 2, 2, False, False, 1)]
    ops, cur, dil = [], 3, 1
    for o, k, stride, bn, relu, pool in plan:
        d = dil
        dil *= stride
        ops.append(nn.Conv2d(cur, o, k, padding=((k - 1) * d) // 2, dilation=d))
        if bn:
            ops.append(nn.BatchNorm2d(o, affine=False))
        if relu:
            ops.append(nn.ReLU(inplace=True))
        if pool > 1:
            ops.append(nn.MaxPool2d(pool))
        cur = o
    if fast:
        ops.append(nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False))
    return ops, dim


class R2D2(nn.Module):
    def __init__(self, net):
        super().__init__()
        ops, dim = r2d2_layers(net)
        self.ops = nn.ModuleList(ops)
        self.clf = nn.Conv2d(dim, 2, 1)
        self.sal = nn.Conv2d(dim, 1, 1)

    def forward(self, x):
        for op in self.ops:
            x = op(x)
        rel = F.softmax(self.clf(x ** 2), dim=1)[:, 1:2]
        s = F.softplus(self.sal(x ** 2))
        return F.normalize(x, p=2, dim=1), rel, s / (1 + s)


def r2d2_extract(net, img, single, top_k):
    H, W = img.shape[2:]
    pool = nn.MaxPool2d(3, 1, 1)
    s, X, Y, S, C, D = 1.0, [], [], [], [], []
    lo, hi = (1.0, 1.0) if single else (max(0.0, 256 / max(H, W)), min(1.0, 1024 / max(H, W)))
    while s + 0.001 >= lo:
        if s - 0.001 <= hi:
            nh, nw = img.shape[2:]
            desc, rel, rep = net(img)
            y, x = ((rep == pool(rep)) & (rep >= 0.7) & (rel >= 0.7))[0, 0].nonzero().t()
            X.append(x.float() * W / nw); Y.append(y.float() * H / nh)
            S.append((32 / s) * torch.ones(len(x))); C.append(rel[0, 0, y, x] * rep[0, 0, y, x])
            D.append(desc[0, :, y, x].t())
        s /= 2 ** 0.25
        img = F.interpolate(img, (round(H * s), round(W * s)), mode="bilinear", align_corners=False)
    scores = torch.cat(C)
    idx = scores.argsort()[-top_k:]
    return torch.stack([torch.cat(X), torch.cat(Y), torch.cat(S)], -1)[idx], torch.cat(D)[idx], scores[idx]


def load_r2d2(path, repo):
    if repo:
        sys.path.insert(0, repo)
        import extract  # naver/r2d2
        net = extract.load_network(path).eval()
        return lambda img, single, k: extract.extract_multiscale(
            net, img, extract.NonMaxSuppression(), min_scale=1.0 if single else 0.0,
            min_size=0 if single else 256, max_size=1e9 if single else 1024)
    ck = torch.load(path, map_location="cpu", weights_only=False)
    net = R2D2(ck["net"])
    net.load_state_dict({k.replace("module.", ""): v for k, v in ck["state_dict"].items()})
    net.eval()
    return lambda img, single, k: r2d2_extract(net, img, single, k)


def load_d2net(path):
    sd = torch.load(path, map_location="cpu", weights_only=True)["model"]
    cfg = [(0, 3, 64, 1, None), (2, 64, 64, 1, "max"), (5, 64, 128, 1, None), (7, 128, 128, 1, "max"),
           (10, 128, 256, 1, None), (12, 256, 256, 1, None), (14, 256, 256, 1, "avg"),
           (17, 256, 512, 2, None), (19, 512, 512, 2, None), (21, 512, 512, 2, None)]
    layers = []
    for idx, i, o, d, pool in cfg:
        c = nn.Conv2d(i, o, 3, padding=d, dilation=d)
        c.weight.data = sd[f"dense_feature_extraction.model.{idx}.weight"]
        c.bias.data = sd[f"dense_feature_extraction.model.{idx}.bias"]
        layers += [c, nn.ReLU()]
        if pool == "max":
            layers.append(nn.MaxPool2d(2, 2))
        if pool == "avg":
            layers.append(nn.AvgPool2d(2, 1))
    model = nn.Sequential(*layers).eval()
    dii = torch.tensor([[0, 1., 0], [0, -2., 0], [0, 1., 0]]).view(1, 1, 3, 3)
    dij = 0.25 * torch.tensor([[1., 0, -1.], [0, 0., 0], [-1., 0, 1.]]).view(1, 1, 3, 3)
    djj = torch.tensor([[0, 0, 0], [1., -2., 1.], [0, 0, 0]]).view(1, 1, 3, 3)
    di = torch.tensor([[0, -0.5, 0], [0, 0, 0], [0, 0.5, 0]]).view(1, 1, 3, 3)
    dj = torch.tensor([[0, 0, 0], [-0.5, 0, 0.5], [0, 0, 0]]).view(1, 1, 3, 3)

    def run(img, single, k):
        x = model(img)
        b, c, h, w = x.shape
        flat = x.view(-1, 1, h, w)
        Dii, Dij, Djj = (F.conv2d(flat, f, padding=1).view(b, c, h, w) for f in (dii, dij, djj))
        det = Dii * Djj - Dij * Dij
        tr = Dii + Djj
        det_ok = torch.min(tr * tr / det <= 7.2, det > 0)
        detected = (x == x.max(1, keepdim=True)[0]) & (x == F.max_pool2d(x, 3, 1, 1)) & det_ok
        pos = detected[0].nonzero().t()
        Di, Dj = (F.conv2d(flat, f, padding=1).view(b, c, h, w) for f in (di, dj))
        sel = (0, pos[0], pos[1], pos[2])
        si = -(Djj[sel] / det[sel] * Di[sel] - Dij[sel] / det[sel] * Dj[sel])
        sj = -(-Dij[sel] / det[sel] * Di[sel] + Dii[sel] / det[sel] * Dj[sel])
        keep = (si.abs() < 0.5) & (sj.abs() < 0.5)
        i, j = pos[1][keep].float() + si[keep], pos[2][keep].float() + sj[keep]
        i0, j0 = i.floor().long().clamp(0, h - 2), j.floor().long().clamp(0, w - 2)
        a, bb = i - i0, j - j0
        f = x[0]
        desc = ((1 - a) * (1 - bb) * f[:, i0, j0] + (1 - a) * bb * f[:, i0, j0 + 1]
                + a * (1 - bb) * f[:, i0 + 1, j0] + a * bb * f[:, i0 + 1, j0 + 1])
        return torch.stack([4 * j + 1.5, 4 * i + 1.5], -1), F.normalize(desc, dim=0).t(), x[sel][keep]
    return run


def load_ref(folder):
    ld = lambda n: torch.from_numpy(np.load(os.path.join(folder, n + ".npy")))
    dil = [1, 1, 2, 2, 4]

    def run(img, single, k):
        x = img
        for l in range(1, 6):
            x = F.conv2d(x, ld(f"conv{l}_weight"), ld(f"conv{l}_bias"), padding=dil[l - 1], dilation=dil[l - 1])
            x = F.batch_norm(x, ld(f"bn{l}_running_mean"), ld(f"bn{l}_running_var"), ld(f"bn{l}_weight"), ld(f"bn{l}_bias"), False, 0.0, 1e-5)
            x = F.relu(x)
        n, c, h, w = x.shape
        d = F.normalize(x.view(n, c // 8, 8, h, w).max(2)[0], p=2, dim=1)
        rel = F.softmax(F.conv2d(d ** 2, ld("clf_weight"), ld("clf_bias")), 1)[:, 1:2]
        s = F.softplus(F.conv2d(d ** 2, ld("sal_weight"), ld("sal_bias")))
        rep = s / (1 + s)
        y, xx = ((rep == F.max_pool2d(rep, 3, 1, 1)) & (rep >= 0.7) & (rel >= 0.7))[0, 0].nonzero().t()
        scores = (rel * rep)[0, 0, y, xx]
        keep = scores.argsort(descending=True)[:k]
        y, xx = y[keep], xx[keep]
        return torch.stack([xx.float(), y.float()], -1), d[0, :, y, xx].t(), scores[keep]
    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", choices=["r2d2", "rord", "ref"], required=True)
    ap.add_argument("--weights", required=True)
    ap.add_argument("--r2d2-repo")
    ap.add_argument("--single-scale", action="store_true")
    ap.add_argument("--bf16", action="store_true", help="run under torch.autocast('cpu', dtype=torch.bfloat16): oneDNN's bf16 convolutions")
    ap.add_argument("--top-k", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("images", nargs="+")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    if a.method == "r2d2":
        fn = load_r2d2(a.weights, a.r2d2_repo)
    elif a.method == "rord":
        fn = load_d2net(a.weights)
    else:
        fn = load_ref(a.weights)
    load_s = time.perf_counter() - t0
    imgs = []
    for p in a.images:
        arr = np.array(Image.open(p).convert("RGB"))
        if a.method == "rord":
            t = torch.from_numpy((arr[:, :, ::-1].astype(np.float64) - [103.939, 116.779, 123.68]).astype(np.float32)).permute(2, 0, 1)[None].contiguous()
        else:
            t = ((torch.from_numpy(arr).permute(2, 0, 1)[None].float() / 255) - MEAN) / STD
        imgs.append(t)
    times, kps = [], 0
    precision = torch.autocast("cpu", dtype=torch.bfloat16) if a.bf16 else contextlib.nullcontext()
    with torch.no_grad(), precision:
        for t in imgs:
            kps += len(fn(t, a.single_scale, a.top_k)[0])
        for _ in range(a.repeats):
            for t in imgs:
                s = time.perf_counter()
                fn(t, a.single_scale, a.top_k)
                times.append(time.perf_counter() - s)
    med = statistics.median(times)
    print(json.dumps({"method": a.method, "peer": "pytorch " + torch.__version__ + (" bf16 autocast" if a.bf16 else ""), "images": len(imgs),
                      "width": imgs[0].shape[3], "height": imgs[0].shape[2], "threads": torch.get_num_threads(),
                      "repeats": a.repeats, "load_s": load_s, "per_image_s_median": med, "per_image_s_min": min(times),
                      "images_per_s": 1 / med, "keypoints_per_image": kps / len(imgs)}, indent=1))


if __name__ == "__main__":
    main()
