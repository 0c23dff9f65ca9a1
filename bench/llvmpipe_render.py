#!/usr/bin/env python3
"""Peer benchmark: render a GLB with Mesa's llvmpipe through pyrender + OSMesa.

Usage:
    bench/.venv/bin/python bench/llvmpipe_render.py VIEWS.json [--out-dir DIR] [--threads N]

Reads the views file written by the Rust side (see bench/README.md), loads the GLB once
(trimesh -> pyrender scene), renders every view `repeats` times with RenderFlags.FLAT at the
requested size and MSAA sample count, and prints ONE JSON object with the timings to stdout.
Everything else goes to stderr.

Timed region: each call of OffscreenRenderer.render(), which draws the frame, resolves MSAA
(blit), reads back colour (RGB8) and depth (float) with glReadPixels and linearises the depth in
numpy. Not timed: GL initialisation, scene load, the first (warm-up) render, which uploads
geometry/textures and JIT-compiles the shaders, and writing images.

MSAA (pyrender 0.1.45, read from its source):
  * Renderer._configure_main_framebuffer() allocates its multisample renderbuffers with a
    hard-coded 4 samples (glRenderbufferStorageMultisample(GL_RENDERBUFFER, 4, ...)).
  * But that FBO path is only used when the platform says supports_framebuffers(), and
    OSMesaPlatform.supports_framebuffers() returns False: stock pyrender on OSMesa draws into the
    OSMesa default framebuffer, which has no multisampling, i.e. 1 sample, whatever you ask.
  This script patches both at run time (see _patch_pyrender): the OSMesa platform is told to use
  the FBO path, and the sample count passed to glRenderbufferStorageMultisample by
  pyrender.renderer is replaced by the requested one (0 = single-sampled for samples=1). The
  allocated count is read back with GL_RENDERBUFFER_SAMPLES and checked. llvmpipe in Mesa 22.3
  supports 1 and 4 samples only (GL_MAX_SAMPLES = 4; 2 and 3 are rounded up to 4): any other
  request exits with status 2.
"""

import argparse
import json
import os
import statistics
import sys
import time

PEER = "llvmpipe (pyrender/OSMesa)"
EXIT_USAGE = 2

# OpenCV camera frame (x right, y down, z forward) -> OpenGL camera frame (x right, y up,
# z backwards): camera_cv_from_camera_gl = diag(1, -1, -1, 1).
CV_FROM_GL = ((1.0, 0.0, 0.0, 0.0), (0.0, -1.0, 0.0, 0.0), (0.0, 0.0, -1.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def log(*args):
    print(*args, file=sys.stderr, flush=True)


def fail(msg, code=1):
    log("llvmpipe_render: " + msg)
    sys.exit(code)


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("views", help="views JSON file")
    ap.add_argument("--out-dir", help="write view_<i>.png and view_<i>_depth.npy here")
    ap.add_argument("--threads", type=int, default=None,
                    help="LP_NUM_THREADS for llvmpipe (0 = rasterise on the calling thread); "
                         "default: llvmpipe's own default (one per CPU)")
    return ap.parse_args()


def read_views(path):
    with open(path, "r", encoding="utf-8") as f:
        v = json.load(f)
    for key in ("scene", "width", "height", "samples", "repeats", "views"):
        if key not in v:
            fail(f"{path}: missing key '{key}'", EXIT_USAGE)
    scene = v["scene"]
    if not os.path.isabs(scene):
        scene = os.path.join(os.path.dirname(os.path.abspath(path)), scene)
    v["scene"] = os.path.normpath(scene)
    v["width"], v["height"] = int(v["width"]), int(v["height"])
    v["samples"], v["repeats"] = int(v["samples"]), int(v["repeats"])
    if v["width"] <= 0 or v["height"] <= 0 or v["repeats"] <= 0 or v["samples"] <= 0:
        fail(f"{path}: width, height, samples and repeats must be positive", EXIT_USAGE)
    if not v["views"]:
        fail(f"{path}: no views", EXIT_USAGE)
    for i, view in enumerate(v["views"]):
        for key in ("fx", "fy", "cx", "cy", "near_m", "far_m", "world_from_camera"):
            if key not in view:
                fail(f"{path}: view {i}: missing key '{key}'", EXIT_USAGE)
        m = view["world_from_camera"]
        if len(m) != 4 or any(len(row) != 4 for row in m):
            fail(f"{path}: view {i}: world_from_camera must be 4x4 (row-major)", EXIT_USAGE)
    return v


def llvmpipe_threads():
    """Names of llvmpipe's rasteriser threads in this process (Mesa names them llvmpipe-<i>)."""
    n = 0
    try:
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/comm") as f:
                if f.read().startswith("llvmpipe"):
                    n += 1
    except OSError:
        return None
    return n


# ---------------------------------------------------------------------------------------------
# pyrender run-time patch (MSAA), see the module docstring.
# ---------------------------------------------------------------------------------------------
def _patch_pyrender(samples):
    import pyrender.renderer as prr
    from pyrender.platforms.osmesa import OSMesaPlatform

    storage_samples = 0 if samples == 1 else samples
    orig = prr.glRenderbufferStorageMultisample

    def storage_multisample(target, _hardcoded_4, internalformat, width, height):
        return orig(target, storage_samples, internalformat, width, height)

    # pyrender.renderer does `from OpenGL.GL import *`: its module global is what it calls.
    prr.glRenderbufferStorageMultisample = storage_multisample
    # Use pyrender's own offscreen FBO path (colour+depth readback) on OSMesa too.
    OSMesaPlatform.supports_framebuffers = lambda self: True
    return storage_samples


def check_samples_supported(samples):
    """Exit 2 unless llvmpipe allocates exactly `samples` (1 = no multisampling)."""
    from OpenGL import GL

    max_samples = int(GL.glGetIntegerv(GL.GL_MAX_SAMPLES))
    storage = 0 if samples == 1 else samples
    got = None
    if storage <= max_samples:
        rb = GL.glGenRenderbuffers(1)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, rb)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, storage, GL.GL_RGBA8, 16, 16)
        got = int(GL.glGetRenderbufferParameteriv(GL.GL_RENDERBUFFER, GL.GL_RENDERBUFFER_SAMPLES))
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)
        GL.glDeleteRenderbuffers(1, [rb])
    if got != storage:
        fail(f"samples={samples} is not available from this llvmpipe (GL_MAX_SAMPLES={max_samples}"
             + ("" if got is None else f"; a request for {storage} allocates {got}")
             + "); llvmpipe supports samples=1 and samples=4. "
             "(Stock pyrender 0.1.45 hard-codes 4 samples in its FBO path and uses 1 on OSMesa.)",
             EXIT_USAGE)
    return max_samples


def check_fbo_samples(renderer, storage_samples):
    """After the first render: what did pyrender's patched FBO really get?"""
    from OpenGL import GL

    r = renderer._renderer
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r._main_cb_ms)
    got = int(GL.glGetRenderbufferParameteriv(GL.GL_RENDERBUFFER, GL.GL_RENDERBUFFER_SAMPLES))
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, 0)
    if got != storage_samples:
        fail(f"pyrender's multisample colour buffer has {got} samples, expected {storage_samples}"
             " (the run-time patch did not take)")


# ---------------------------------------------------------------------------------------------
# Scene: trimesh -> pyrender, converting materials ourselves (see README "pitfalls").
# ---------------------------------------------------------------------------------------------
def _rgba_factor(value):
    import numpy as np

    if value is None:
        return np.ones(4)
    c = np.asarray(value, dtype=np.float64).reshape(-1)
    if np.issubdtype(np.asarray(value).dtype, np.integer):  # trimesh keeps factors as uint8
        c = c / 255.0
    if c.size == 3:
        c = np.append(c, 1.0)
    return c


def _vertex_colours(raw, n):
    import numpy as np

    if raw is None:
        return None
    c = np.asarray(raw)
    if len(c) != n:
        return None
    if c.dtype == np.uint8:
        c = c.astype(np.float32) / 255.0
    elif c.dtype == np.uint16:
        c = c.astype(np.float32) / 65535.0
    else:
        c = c.astype(np.float32)
    if c.shape[1] == 3:
        c = np.concatenate([c, np.ones((n, 1), np.float32)], axis=1)
    return c


def _material(tm_material, stats):
    import pyrender
    import trimesh

    if isinstance(tm_material, trimesh.visual.material.PBRMaterial):
        alpha_mode = tm_material.alphaMode or "OPAQUE"
        if alpha_mode == "MASK":
            stats["mask_materials"] += 1
        tex = tm_material.baseColorTexture
        return pyrender.MetallicRoughnessMaterial(
            baseColorFactor=_rgba_factor(tm_material.baseColorFactor),
            baseColorTexture=tex,
            alphaMode=alpha_mode,
            alphaCutoff=tm_material.alphaCutoff,
            doubleSided=bool(tm_material.doubleSided),
        )
    if isinstance(tm_material, trimesh.visual.material.SimpleMaterial):
        return pyrender.MetallicRoughnessMaterial(
            baseColorFactor=_rgba_factor(tm_material.diffuse),
            baseColorTexture=tm_material.image, alphaMode="OPAQUE", doubleSided=False)
    # glTF default material: white, opaque, single-sided.
    return pyrender.MetallicRoughnessMaterial(baseColorFactor=[1.0, 1.0, 1.0, 1.0],
                                             alphaMode="OPAQUE", doubleSided=False)


def load_scene(path):
    import numpy as np
    import pyrender
    import trimesh

    stats = {"skipped_geometries": 0, "mask_materials": 0, "vertex_colour_primitives": 0,
             "textured_primitives": 0}
    # process=False is what trimesh's glTF loader uses anyway (no vertex merging); force='scene'
    # keeps the node graph. trimesh neither re-centres nor re-orients glTF: the graph holds the
    # glTF node transforms and nothing else (the self-test checks it).
    tm = trimesh.load(path, force="scene", process=False)
    meshes = {}
    for name, geom in tm.geometry.items():
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            stats["skipped_geometries"] += 1
            continue
        n = len(geom.vertices)
        vis = geom.visual
        uv = colours = None
        material = None
        if isinstance(vis, trimesh.visual.TextureVisuals):
            material = vis.material
            if vis.uv is not None and len(vis.uv) == n:
                uv = np.asarray(vis.uv, dtype=np.float32)
            # With a material, trimesh's glTF loader puts COLOR_0 here, where
            # pyrender.Mesh.from_trimesh never looks.
            colours = _vertex_colours(vis.vertex_attributes.get("color"), n)
        elif vis.kind == "vertex":
            colours = _vertex_colours(vis.vertex_colors, n)
        elif vis.kind == "face":
            stats["skipped_geometries"] += 1  # glTF cannot produce face colours
            continue
        mat = _material(material, stats)
        if uv is None:
            mat.baseColorTexture = None
        if mat.baseColorTexture is not None:
            stats["textured_primitives"] += 1
        if colours is not None:
            stats["vertex_colour_primitives"] += 1
        prim = pyrender.Primitive(
            positions=np.asarray(geom.vertices, dtype=np.float32),
            indices=np.asarray(geom.faces, dtype=np.uint32),
            texcoord_0=uv, color_0=colours, material=mat, mode=pyrender.constants.GLTF.TRIANGLES)
        meshes[name] = (pyrender.Mesh(primitives=[prim], name=name), len(geom.faces))

    scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
    triangles = 0
    for node in tm.graph.nodes_geometry:
        world_from_node, geom_name = tm.graph[node]
        if geom_name not in meshes:
            continue
        mesh, nfaces = meshes[geom_name]
        scene.add(mesh, pose=np.asarray(world_from_node, dtype=np.float64))
        triangles += nfaces
    return scene, triangles, stats


def main():
    args = parse_args()
    views = read_views(args.views)

    # Before anything loads Mesa: platform and llvmpipe thread count.
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    if args.threads is not None:
        if args.threads < 0:
            fail("--threads must be >= 0", EXIT_USAGE)
        os.environ["LP_NUM_THREADS"] = str(args.threads)
    threads_env = os.environ.get("LP_NUM_THREADS")

    # Keep stdout for the one JSON object.
    real_stdout, sys.stdout = sys.stdout, sys.stderr

    import numpy as np
    import pyrender
    from OpenGL import GL

    samples = views["samples"]
    width, height = views["width"], views["height"]
    storage_samples = _patch_pyrender(samples)

    t0 = time.perf_counter()
    renderer = pyrender.OffscreenRenderer(width, height)
    gl_init_s = time.perf_counter() - t0
    gl_version = GL.glGetString(GL.GL_VERSION).decode()
    gl_renderer = GL.glGetString(GL.GL_RENDERER).decode()
    max_samples = check_samples_supported(samples)

    t0 = time.perf_counter()
    scene, triangles, stats = load_scene(views["scene"])
    load_s = time.perf_counter() - t0
    log(f"loaded {views['scene']}: {triangles} triangles in {load_s:.3f} s; {stats}")
    if stats["mask_materials"]:
        log(f"warning: {stats['mask_materials']} MASK material(s): pyrender's flat shader has no "
            "alpha test, they render as opaque")

    cam = pyrender.IntrinsicsCamera(fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=1.0, zfar=10.0)
    cam_node = scene.add(cam, pose=np.eye(4))
    cv_from_gl = np.array(CV_FROM_GL)
    flags = pyrender.RenderFlags.FLAT  # OffscreenRenderer returns (colour RGB8, depth)

    def set_view(view):
        cam.fx, cam.fy = float(view["fx"]), float(view["fy"])
        cam.cx, cam.cy = float(view["cx"]), float(view["cy"])
        cam.znear, cam.zfar = float(view["near_m"]), float(view["far_m"])
        pose = np.asarray(view["world_from_camera"], dtype=np.float64) @ cv_from_gl
        scene.set_pose(cam_node, pose)

    # Warm-up (not timed): uploads buffers and textures (with mipmaps), JIT-compiles shaders.
    set_view(views["views"][0])
    t0 = time.perf_counter()
    renderer.render(scene, flags=flags)
    warmup_s = time.perf_counter() - t0
    check_fbo_samples(renderer, storage_samples)
    observed_threads = llvmpipe_threads()

    if args.out_dir:
        os.makedirs(args.out_dir, exist_ok=True)
    frame_s = []
    per_view_ms = [[] for _ in views["views"]]
    for rep in range(views["repeats"]):
        for i, view in enumerate(views["views"]):
            set_view(view)
            t0 = time.perf_counter()
            color, depth = renderer.render(scene, flags=flags)
            dt = time.perf_counter() - t0
            frame_s.append(dt)
            per_view_ms[i].append(dt * 1e3)
            if rep == 0 and args.out_dir:  # not timed
                from PIL import Image
                Image.fromarray(np.ascontiguousarray(color)).save(
                    os.path.join(args.out_dir, f"view_{i}.png"))
                np.save(os.path.join(args.out_dir, f"view_{i}_depth.npy"),
                        np.ascontiguousarray(depth, dtype=np.float32))

    renderer.delete()
    n_frames = len(frame_s)
    render_s_total = sum(frame_s)
    result = {
        "peer": PEER,
        "mesa_version": f"{gl_version}; {gl_renderer}",
        "gl_version": gl_version,
        "gl_renderer": gl_renderer,
        "pyrender_version": pyrender.__version__,
        "samples": samples,
        "msaa": ("pyrender 0.1.45 hard-codes 4 MSAA samples in its FBO path and, on OSMesa, "
                 "does not use that path at all (1 sample); patched at run time to use the FBO "
                 f"path with {samples} sample(s), verified with GL_RENDERBUFFER_SAMPLES; "
                 f"GL_MAX_SAMPLES={max_samples}"),
        "width": width,
        "height": height,
        "views": len(views["views"]),
        "repeats": views["repeats"],
        "frames": n_frames,
        "gl_init_s": gl_init_s,
        "load_s": load_s,
        "warmup_s": warmup_s,
        "render_s_total": render_s_total,
        "frames_per_s": n_frames / render_s_total,
        "mpix_per_s": n_frames * width * height / render_s_total / 1e6,
        "median_view_ms": statistics.median(frame_s) * 1e3,
        "min_view_ms": min(frame_s) * 1e3,
        "per_view_median_ms": [statistics.median(v) for v in per_view_ms],
        "triangles": triangles,
        "lp_num_threads": threads_env if threads_env is not None else "default",
        "llvmpipe_threads_observed": observed_threads,
        "cpus": len(os.sched_getaffinity(0)),
        "scene": views["scene"],
        "load_stats": stats,
    }
    sys.stdout = real_stdout
    print(json.dumps(result))


if __name__ == "__main__":
    main()
