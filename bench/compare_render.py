#!/usr/bin/env python3
"""Ours vs llvmpipe on the same views, alternating A B A B in one run.

    cargo build --release -p ref-dataset
    bench/.venv/bin/python bench/compare_render.py [--scene city|PATH] [--samples 4] [--rounds 3]
        [--views-file VIEWS.json] [--repeats 5]

Without --views-file, `ref-dataset bench render --write-views` writes the 8-camera nadir rig
over the scene (the city is exported as a GLB next to the views file). Each round runs
`ref-dataset bench render --views-file V --json` and `llvmpipe_render.py V`; the figure of
merit is views per second (median per round), and the ratio is ours / llvmpipe per round.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def run_json(cmd):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="city")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--views-file")
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "ref-dataset"))
    a = ap.parse_args()
    work = tempfile.mkdtemp(prefix="ref-bench-")
    views = a.views_file
    if views is None:
        views = os.path.join(work, "views.json")
        subprocess.run([a.bin, "bench", "render", "--scene", a.scene, "--samples", str(a.samples),
                        "--repeats", str(a.repeats), "--write-views", views], check=True,
                       stdout=subprocess.DEVNULL)
    ours, peer = [], []
    for r in range(a.rounds):
        o = run_json([a.bin, "bench", "render", "--views-file", views, "--repeats", str(a.repeats), "--json"])
        p = run_json([sys.executable, os.path.join(HERE, "llvmpipe_render.py"), views])
        ours.append(o["views_per_s"])
        peer.append(p["frames_per_s"])
        print(f"round {r + 1}: ours {o['views_per_s']:.1f} views/s ({o['mpix_per_s']:.1f} Mpix/s), "
              f"llvmpipe {p['frames_per_s']:.1f} views/s ({p['mpix_per_s']:.1f} Mpix/s), "
              f"ratio {o['views_per_s'] / p['frames_per_s']:.2f}", file=sys.stderr)
    ratios = [o / p for o, p in zip(ours, peer)]
    print(json.dumps({
        "views_file": views, "samples": o["samples"], "width": o["width"], "height": o["height"],
        "scene_triangles": o["scene_triangles"], "threads": o["threads"],
        "ours_views_per_s": ours, "llvmpipe_views_per_s": peer,
        "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios),
        "llvmpipe": p["mesa_version"],
    }, indent=1))


if __name__ == "__main__":
    main()
