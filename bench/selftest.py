#!/usr/bin/env python3
"""Self-test of llvmpipe_render.py's camera, image and depth conventions.

    bench/.venv/bin/python bench/selftest.py [--keep DIR]

Writes a small GLB with trimesh (metres, Y up, all on the ground plane y = 0, seen from above):
  * a grey 10 m x 10 m ground (vertex colours),
  * a red 2 m square centred at world x = +3 (geometry at the origin, moved by its node
    transform, so node transforms are checked too),
  * a green 2 m square centred at world z = -3,
  * a 0.4 m white marker at the origin,
  * a textured 2 m square centred at (x, z) = (-3, +3) whose texture has four coloured
    quadrants, mapped so that the image's top-left corner is at the square's (-x, -z) corner,
  * a 2 m square centred at (+3, +3): grey texture (200) x base colour factor (0.5, 1, 1) x
    vertex colour (1, 0.5, 1), which pyrender's FLAT shader multiplies as stored (sRGB texel
    times the factors, no linearisation): (100, 100, 200).
Then renders it with a camera 10 m above the origin looking straight down (OpenCV frame:
camera z = world -y, camera x = world +x, camera y = world +z) and checks that red is on the
right, green at the top, the texture upright, the depth at the centre 10 m, that an off-centre
principal point moves the marker to (cx, cy), and that samples=2 is refused with exit status 2.
Prints "N passed, N failed".
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import trimesh
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "llvmpipe_render.py")

# Camera 10 m above the origin, looking down: columns are camera x, y, z in world coordinates.
H = 10.0
WORLD_FROM_CAMERA = [[1, 0, 0, 0], [0, 0, -1, H], [0, 1, 0, 0], [0, 0, 0, 1]]
W, HT, F = 320, 240, 200.0


def quad(x0, x1, z0, z1, y=0.0):
    """Two triangles, counter-clockwise seen from +y (front face up)."""
    v = np.array([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], dtype=np.float64)
    # Seen from +y looking down -y, with x right and z down on screen (as our camera sees it),
    # (x0,z0) -> (x0,z1) -> (x1,z1) is counter-clockwise about +y.
    f = np.array([[0, 3, 2], [0, 2, 1]])
    return v, f


def coloured(x0, x1, z0, z1, rgba, y=0.0):
    v, f = quad(x0, x1, z0, z1, y)
    return trimesh.Trimesh(v, f, vertex_colors=np.tile(rgba, (4, 1)), process=False)


def build_glb(path):
    scene = trimesh.Scene()
    scene.add_geometry(coloured(-5, 5, -5, 5, [128, 128, 128, 255]), geom_name="ground")
    red = coloured(-1, 1, -1, 1, [255, 0, 0, 255])
    t = np.eye(4)
    t[:3, 3] = [3.0, 0.01, 0.0]
    scene.add_geometry(red, geom_name="red", transform=t)
    scene.add_geometry(coloured(-1, 1, -4, -2, [0, 255, 0, 255], y=0.01), geom_name="green")
    scene.add_geometry(coloured(-0.2, 0.2, -0.2, 0.2, [255, 255, 255, 255], y=0.02),
                       geom_name="marker")

    # Texture quadrants: top-left blue, top-right yellow, bottom-left magenta, bottom-right cyan.
    img = np.zeros((64, 64, 3), np.uint8)
    img[:32, :32] = [0, 0, 255]
    img[:32, 32:] = [255, 255, 0]
    img[32:, :32] = [255, 0, 255]
    img[32:, 32:] = [0, 255, 255]
    v, f = quad(-4, -2, 2, 4, y=0.01)
    # trimesh UVs have v up (it writes glTF v' = 1 - v): image top-left <-> vertex (x0, z0).
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float64)
    mat = trimesh.visual.material.PBRMaterial(baseColorTexture=Image.fromarray(img),
                                              baseColorFactor=[255, 255, 255, 255])
    tex = trimesh.Trimesh(v, f, visual=trimesh.visual.TextureVisuals(uv=uv, material=mat),
                          process=False)
    scene.add_geometry(tex, geom_name="textured")

    # Texture x base colour factor x vertex colour (COLOR_0 next to a material: trimesh keeps it
    # in visual.vertex_attributes, where pyrender.Mesh.from_trimesh does not look).
    v, f = quad(2, 4, 2, 4, y=0.01)
    mat = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.new("RGB", (4, 4), (200, 200, 200)),
        baseColorFactor=[0.5, 1.0, 1.0, 1.0])
    vis = trimesh.visual.TextureVisuals(uv=uv, material=mat)
    # uint8: trimesh 4.5's exporter casts float colours to uint8 without scaling (1.0 -> 1).
    vis.vertex_attributes["color"] = np.tile([255, 128, 255, 255], (4, 1)).astype(np.uint8)
    scene.add_geometry(trimesh.Trimesh(v, f, visual=vis, process=False), geom_name="modulated")
    scene.export(path)


def run(views_path, out_dir=None, extra=()):
    cmd = [sys.executable, SCRIPT, views_path] + (["--out-dir", out_dir] if out_dir else [])
    cmd += list(extra)
    p = subprocess.run(cmd, capture_output=True, text=True)
    return p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", help="write the test files here instead of a temporary folder")
    args = ap.parse_args()
    work = args.keep or tempfile.mkdtemp(prefix="llvmpipe_selftest_")
    os.makedirs(work, exist_ok=True)
    passed, failed = 0, 0

    def check(name, ok, detail=""):
        nonlocal passed, failed
        print(("ok   " if ok else "FAIL ") + name + (f"  ({detail})" if detail else ""))
        if ok:
            passed += 1
        else:
            failed += 1

    build_glb(os.path.join(work, "test.glb"))
    base = {"scene": "test.glb", "width": W, "height": HT, "repeats": 2}
    view = {"fx": F, "fy": F, "cx": W / 2, "cy": HT / 2, "near_m": 1.0, "far_m": 100.0,
            "world_from_camera": WORLD_FROM_CAMERA}
    off = dict(view, cx=100.0, cy=80.0)

    for samples in (1, 4):
        vpath = os.path.join(work, f"views_s{samples}.json")
        with open(vpath, "w") as fh:
            json.dump(dict(base, samples=samples, views=[view, off]), fh)
        out = os.path.join(work, f"out_s{samples}")
        p = run(vpath, out, ["--threads", "2"])
        check(f"samples={samples}: exit 0", p.returncode == 0,
              "" if p.returncode == 0 else p.stderr.strip()[-500:])
        if p.returncode != 0:
            continue
        lines = [ln for ln in p.stdout.splitlines() if ln.strip()]
        res = json.loads(lines[-1]) if lines else {}
        check(f"samples={samples}: one JSON object on stdout", len(lines) == 1)
        check(f"samples={samples}: triangles", res.get("triangles") == 12, res.get("triangles"))
        check(f"samples={samples}: reported samples", res.get("samples") == samples)

        c = np.asarray(Image.open(os.path.join(out, "view_0.png")).convert("RGB")).astype(int)
        d = np.load(os.path.join(out, "view_0_depth.npy"))
        check(f"samples={samples}: image size", c.shape == (HT, W, 3), c.shape)
        # red square centred at x=+3: u = cx + f*3/H = 220; green at z=-3: v = cy - 60 = 60.
        check(f"samples={samples}: red on the right", list(c[120, 220]) == [255, 0, 0],
              list(c[120, 220]))
        check(f"samples={samples}: green at the top", list(c[60, 160]) == [0, 255, 0],
              list(c[60, 160]))
        check(f"samples={samples}: ground grey", list(c[200, 100]) == [128, 128, 128],
              list(c[200, 100]))
        # Textured square centred at (-3, +3): image centre (100, 180), +-20 px; quadrants.
        quads = {"top-left blue": ((170, 90), [0, 0, 255]),
                 "top-right yellow": ((170, 110), [255, 255, 0]),
                 "bottom-left magenta": ((190, 90), [255, 0, 255]),
                 "bottom-right cyan": ((190, 110), [0, 255, 255])}
        for qn, ((r, col), rgb) in quads.items():
            check(f"samples={samples}: texture {qn}", list(c[r, col]) == rgb, list(c[r, col]))
        mod = c[180, 220]
        check(f"samples={samples}: texture x factor x vertex colour = (100, 100, 200)",
              bool(np.all(np.abs(mod - [100, 100, 200]) <= 1)), list(mod))
        check(f"samples={samples}: depth at centre = marker at 9.98 m",
              abs(float(d[120, 160]) - (H - 0.02)) < 2e-3, float(d[120, 160]))
        check(f"samples={samples}: depth on ground = 10 m", abs(float(d[200, 100]) - H) < 2e-3,
              float(d[200, 100]))
        check(f"samples={samples}: depth 0 where nothing", float(d[0, 0]) == 0.0, float(d[0, 0]))

        # Marker (white, 0.4 m = 8 px) centroid: at (cx, cy) in both views.
        for vi, (cx, cy) in enumerate([(W / 2, HT / 2), (100.0, 80.0)]):
            ci = np.asarray(Image.open(os.path.join(out, f"view_{vi}.png")).convert("RGB"))
            m = np.all(ci.astype(int) > 240, axis=2)  # white (MSAA edges excluded)
            ys, xs = np.nonzero(m)
            if len(xs) == 0:
                check(f"samples={samples}: view {vi} marker visible", False)
                continue
            # pixel (i, j) has its centre at (j + 0.5, i + 0.5)
            mx, my = xs.mean() + 0.5, ys.mean() + 0.5
            check(f"samples={samples}: view {vi} marker centred at ({cx}, {cy})",
                  abs(mx - cx) < 0.51 and abs(my - cy) < 0.51 and len(xs) == 64,
                  f"centroid ({mx:.2f}, {my:.2f}), {len(xs)} px")

    vpath = os.path.join(work, "views_s2.json")
    with open(vpath, "w") as fh:
        json.dump(dict(base, samples=2, views=[view]), fh)
    p = run(vpath)
    check("samples=2 refused with exit 2", p.returncode == 2 and p.stdout == "",
          f"rc={p.returncode}: {p.stderr.strip()[-300:]}")

    print(f"{passed} passed, {failed} failed")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
