//! Geometry stage of one chunk: transform vertices to clip space, reject, cull, light, clip
//! and set up its triangles (in their order, so the output is deterministic).

use glam::{Mat3, Vec3, Vec4};

use crate::clip::{ATTRS, ClipVertex, Planes};
use crate::config::CullMode;
use crate::frame::FrameStats;
use crate::scene::{Chunk, RasterScene};
use crate::setup::{PLANES, Tri, setup};

/// World-to-clip transform and what the stage needs of the config.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ViewTransform {
    /// `clip = m * p_in_world + t`, clip = (X, Y, W).
    pub m: Mat3,
    pub t: Vec3,
    pub planes: Planes,
    pub width: u32,
    pub height: u32,
    pub cull: CullMode,
    /// Unit vector towards the sun, world frame (the legacy Lambert term of `render`).
    pub sun: Vec3,
    pub ambient: f32,
    /// A lit render's unit vector towards the sun, world frame: colours carry base colour
    /// times vertex colour only, and the last attribute carries `max(0, n . l)` for every
    /// material that is not unlit (the shader applies the light). `None`: the legacy path.
    pub light_dir: Option<Vec3>,
    /// A depth-only pass (a shadow map): no colour, and only the 1/W plane is set up for
    /// triangles that are not alpha-tested.
    pub depth_only: bool,
}

impl ViewTransform {
    #[inline]
    pub fn clip_of(&self, p: Vec3) -> Vec3 {
        self.m * p + self.t
    }

    /// Whether a chunk's bounding box is wholly outside the view.
    pub fn rejects_box(&self, min: Vec3, max: Vec3) -> bool {
        let corners: [Vec3; 8] = std::array::from_fn(|i| {
            self.clip_of(Vec3::new(
                if i & 1 == 0 { min.x } else { max.x },
                if i & 2 == 0 { min.y } else { max.y },
                if i & 4 == 0 { min.z } else { max.z },
            ))
        });
        self.planes.rejects_all(&corners)
    }
}

/// Triangles of one chunk set up for rasterisation, and counters.
pub(crate) fn process_chunk(scene: &RasterScene, chunk: &Chunk, view: &ViewTransform) -> (Vec<Tri>, FrameStats) {
    let mut stats = FrameStats { triangles_submitted: chunk.triangles.len() as u64, ..FrameStats::default() };
    let draw = &scene.draws[chunk.mesh as usize];
    let material = &scene.materials[draw.material as usize];
    let cull_back = match view.cull {
        CullMode::None => false,
        CullMode::Back => true,
        CullMode::Material => !material.double_sided,
    };
    let planes = if view.depth_only && !scene.alpha_tested(chunk.mesh) { 1 } else { PLANES };
    let clip: Vec<Vec3> = chunk.positions.iter().map(|&p| view.clip_of(p)).collect();
    let codes: Vec<u16> = clip.iter().map(|&c| view.planes.outcode(c)).collect();
    let mut out = Vec::with_capacity(chunk.triangles.len() / 2);
    let mut polygon = Vec::with_capacity(12);
    for tri in &chunk.triangles {
        let [i0, i1, i2] = tri.map(|i| i as usize);
        let (k0, k1, k2) = (codes[i0], codes[i1], codes[i2]);
        if (k0 & k1 & k2) >> 8 != 0 {
            continue;
        }
        let c = [clip[i0], clip[i1], clip[i2]];
        // Orientation in homogeneous coordinates, valid even across the camera plane:
        // counter-clockwise (glTF front) faces have a negative determinant here.
        let det = c[0].dot(c[1].cross(c[2]));
        let front = det < 0.0;
        if cull_back && !front {
            continue;
        }
        let uv = |i: usize| chunk.uvs.as_ref().map_or([0.0, 0.0], |u| [u[i].x, u[i].y]);
        // Lit by the legacy Lambert term, or by the sun of a lit render.
        let shaded = match view.light_dir {
            None => material.lit,
            Some(_) => !material.unlit,
        };
        // Flat normal of a lit triangle without vertex normals, once per triangle.
        let face_normal = match (shaded, &chunk.normals) {
            (true, None) => {
                let p = &chunk.positions;
                (p[i1] - p[i0]).cross(p[i2] - p[i0]).normalize_or_zero()
            }
            _ => Vec3::ZERO,
        };
        let normal = |i: usize| -> Vec3 {
            let n = match &chunk.normals {
                Some(n) => n[i].normalize_or_zero(),
                None => face_normal,
            };
            if front { n } else { -n }
        };
        // Colour and the clamped cosine towards the sun of a lit render.
        let color = |i: usize| -> (Vec4, f32) {
            let vc = chunk.colors.as_ref().map_or(Vec4::ONE, |c| c[i]);
            let mut col = material.base * vc;
            if view.depth_only {
                return (col, 0.0);
            }
            match view.light_dir {
                None if material.lit => {
                    let l = view.ambient + (1.0 - view.ambient) * normal(i).dot(view.sun).max(0.0);
                    col = Vec4::new(col.x * l, col.y * l, col.z * l, col.w);
                    (col, 0.0)
                }
                Some(l) if shaded => (col, normal(i).dot(l).max(0.0)),
                _ => (col, 0.0),
            }
        };
        let vertex = |i: usize| -> ClipVertex {
            let [u, v] = uv(i);
            let (col, n_dot_l) = color(i);
            let attr: [f32; ATTRS] = [u, v, col.x, col.y, col.z, col.w, n_dot_l];
            ClipVertex { pos: clip[i], attr }
        };
        let verts = [vertex(i0), vertex(i1), vertex(i2)];
        let clip_mask = (k0 | k1 | k2) & 0x3f;
        if clip_mask == 0 {
            if let Some(t) = setup(&verts, chunk.mesh, view.width, view.height, planes) {
                out.push(t);
            }
            continue;
        }
        stats.triangles_clipped += 1;
        view.planes.clip(&verts, clip_mask, &mut polygon);
        for k in 1..polygon.len().saturating_sub(1) {
            let fan = [polygon[0], polygon[k], polygon[k + 1]];
            if let Some(t) = setup(&fan, chunk.mesh, view.width, view.height, planes) {
                out.push(t);
            }
        }
    }
    stats.triangles_rasterised = out.len() as u64;
    (out, stats)
}
