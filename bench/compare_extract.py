#!/usr/bin/env python3
"""A/B rounds of feature extraction: `ref-dataset bench extract` against `bench/torch_extract.py`
(PyTorch) on the same images, weights and thread count, alternating, in one run.

  python bench/compare_extract.py --method r2d2 --weights W.pt --single-scale --rounds 3 IMG...
  python bench/compare_extract.py ... --bf16 IMG...   # both sides in bf16 (ours: --precision bf16; PyTorch: autocast)

Prints each round's per-image medians and the ratio ours / PyTorch (below 1: we are faster).
"""
import argparse, json, statistics, subprocess, sys, os

ap = argparse.ArgumentParser()
ap.add_argument("--method", required=True)
ap.add_argument("--weights", required=True)
ap.add_argument("--torch-weights", help="weights for the PyTorch side if they differ (ReF: the exported/ folder)")
ap.add_argument("--single-scale", action="store_true")
ap.add_argument("--bf16", action="store_true", help="ours with --precision bf16, PyTorch under torch.autocast('cpu', bfloat16) (oneDNN's bf16 convolutions)")
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--binary", default="target/release/ref-dataset")
ap.add_argument("--python", default=sys.executable)
ap.add_argument("images", nargs="+")
a = ap.parse_args()

ours_cmd = [a.binary, "bench", "extract", "--method", a.method, "--weights", a.weights, "--repeats", str(a.repeats), "--json", "--top-k", "5000"]
peer_cmd = [a.python, os.path.join(os.path.dirname(__file__), "torch_extract.py"), "--method", a.method, "--weights", a.torch_weights or a.weights,
            "--repeats", str(a.repeats), "--threads", str(a.threads)]
if a.single_scale:
    ours_cmd.append("--single-scale")
    peer_cmd.append("--single-scale")
if a.bf16:
    ours_cmd += ["--precision", "bf16"]
    peer_cmd.append("--bf16")
env = dict(os.environ, RAYON_NUM_THREADS=str(a.threads))
ours, peer = [], []
for r in range(a.rounds):
    o = json.loads(subprocess.run(ours_cmd + a.images, check=True, capture_output=True, text=True, env=env).stdout)
    p = json.loads(subprocess.run(peer_cmd + a.images, check=True, capture_output=True, text=True, env=env).stdout)
    ours.append(o["per_image_s_median"]); peer.append(p["per_image_s_median"])
    print(f"round {r + 1}: ours {1e3 * ours[-1]:.0f} ms/image ({o['keypoints_per_image']:.0f} kp), "
          f"{p['peer']} {1e3 * peer[-1]:.0f} ms/image ({p['keypoints_per_image']:.0f} kp), ratio {ours[-1] / peer[-1]:.2f}")
mo, mp = statistics.median(ours), statistics.median(peer)
print(json.dumps({"method": a.method, "single_scale": a.single_scale, "bf16": a.bf16, "threads": a.threads, "ours_s": mo, "peer_s": mp, "ratio": mo / mp,
                  "rounds": list(zip(ours, peer))}))
