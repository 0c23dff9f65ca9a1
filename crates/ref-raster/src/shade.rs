//! Shading: perspective-correct attributes at a point, texture lookup, alpha test.
//!
//! Vertex colours already carry the material's base colour factor and, for lit materials of
//! [`crate::render`], the Lambert term (computed per vertex in the geometry stage); the shader
//! multiplies them by the filtered texture. In a [`crate::render_lit`] render the shader then
//! applies the sun (see `crate::light`) to every material that is not unlit, with the shadow
//! map looked up at the point reconstructed from the pixel position and W.

use glam::Vec2;

use crate::light::ViewLight;
use crate::scene::RasterScene;
use crate::setup::Tri;
use crate::texture::{MipTexture, SampleParams};

/// The triangle's planes evaluated at a point: 1/W, W, the perspective-correct vertex
/// colour, and u/W, v/W (kept divided, for the analytic derivatives).
struct Interpolated {
    iw: f32,
    w: f32,
    rgba: [f32; 4],
    pu: f32,
    pv: f32,
}

impl Interpolated {
    #[inline]
    fn at(tri: &Tri, x: f32, y: f32) -> Interpolated {
        let iw = tri.plane(0, x, y);
        let w = 1.0 / iw;
        let rgba = [tri.plane(3, x, y) * w, tri.plane(4, x, y) * w, tri.plane(5, x, y) * w, tri.plane(6, x, y) * w];
        Interpolated { iw, w, rgba, pu: tri.plane(1, x, y), pv: tri.plane(2, x, y) }
    }
}

/// Shading state of one triangle, resolved once before its pixels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TriShader<'a> {
    /// The mesh the shader was made for (for caching by mesh).
    pub mesh: u32,
    texture: Option<&'a MipTexture>,
    alpha_cutoff: Option<f32>,
    params: &'a SampleParams,
    /// The sun, for materials it lights.
    light: Option<&'a ViewLight>,
}

impl<'a> TriShader<'a> {
    /// The shader of `tri`'s material; `light` is the sun of a lit render (ignored for unlit
    /// materials, and not needed for alpha tests).
    pub fn new(
        scene: &'a RasterScene,
        tri: &Tri,
        params: &'a SampleParams,
        light: Option<&'a ViewLight>,
    ) -> TriShader<'a> {
        let draw = &scene.draws[tri.mesh as usize];
        let material = &scene.materials[draw.material as usize];
        let texture = match material.texture {
            Some(t) if draw.has_uvs => scene.textures.get(t as usize).map(|t| &**t),
            _ => None,
        };
        let light = light.filter(|_| !material.unlit);
        TriShader { mesh: tri.mesh, texture, alpha_cutoff: material.alpha_cutoff, params, light }
    }

    /// Applies the sun at `(x, y)` with depth `w` to a colour (nothing when unlit).
    #[inline]
    fn light(&self, tri: &Tri, x: f32, y: f32, w: f32, rgb: &mut [f32; 3]) {
        if let Some(light) = self.light {
            let n_dot_l = (tri.plane(7, x, y) * w).max(0.0);
            let f = light.factor(x * w, y * w, w, n_dot_l);
            for c in 0..3 {
                rgb[c] *= f[c];
            }
        }
    }

    /// Whether shading reads a texture (and so needs UV derivatives).
    pub fn textured(&self) -> bool {
        self.texture.is_some()
    }

    /// Linear RGBA at pixel position `(x, y)`, unlit (the albedo). `derivs` are the quad's UV derivatives along
    /// x and y; without them (a helper pixel of the quad was beyond the horizon) the analytic
    /// derivatives at `(x, y)` are used.
    #[inline]
    pub fn rgba(&self, tri: &Tri, x: f32, y: f32, derivs: Option<(Vec2, Vec2)>) -> [f32; 4] {
        let Interpolated { iw, w, mut rgba, pu, pv } = Interpolated::at(tri, x, y);
        if let Some(texture) = self.texture {
            let uv = Vec2::new(pu * w, pv * w);
            let (ddx, ddy) = derivs.unwrap_or_else(|| {
                // d(p / iw) = (dp * iw - p * diw) / iw^2
                let [_, iwx, iwy] = tri.planes[0];
                let [_, ux, uy] = tri.planes[1];
                let [_, vx, vy] = tri.planes[2];
                let w2 = w * w;
                (
                    Vec2::new((ux * iw - pu * iwx) * w2, (vx * iw - pv * iwx) * w2),
                    Vec2::new((uy * iw - pu * iwy) * w2, (vy * iw - pv * iwy) * w2),
                )
            });
            let t = texture.sample(uv, ddx, ddy, self.params);
            for c in 0..4 {
                rgba[c] *= t[c];
            }
        }
        rgba
    }

    /// Linear RGB at four points of one 2x2 quad that share the quad's UV derivatives:
    /// the texture's level of detail is computed once. Same values as four [`TriShader::shade`]
    /// calls with `Some(derivs)`.
    #[inline]
    pub fn shade_quad(&self, tri: &Tri, points: [(f32, f32); 4], derivs: (Vec2, Vec2)) -> [[f32; 3]; 4] {
        let mut rgba = [[0f32; 4]; 4];
        let mut uvs = [Vec2::ZERO; 4];
        let mut ws = [0f32; 4];
        for (k, &(x, y)) in points.iter().enumerate() {
            let i = Interpolated::at(tri, x, y);
            rgba[k] = i.rgba;
            ws[k] = i.w;
            uvs[k] = Vec2::new(i.pu * i.w, i.pv * i.w);
        }
        if let Some(texture) = self.texture {
            let t = texture.sample_quad(uvs, derivs.0, derivs.1, self.params);
            for k in 0..4 {
                for c in 0..4 {
                    rgba[k][c] *= t[k][c];
                }
            }
        }
        let mut rgb = rgba.map(|[r, g, b, _]| [r, g, b]);
        if self.light.is_some() {
            for (k, &(x, y)) in points.iter().enumerate() {
                self.light(tri, x, y, ws[k], &mut rgb[k]);
            }
        }
        rgb
    }

    /// Linear RGB at pixel position `(x, y)`: [`TriShader::rgba`], lit by the sun in a lit
    /// render.
    #[inline]
    pub fn shade(&self, tri: &Tri, x: f32, y: f32, derivs: Option<(Vec2, Vec2)>) -> [f32; 3] {
        let [r, g, b, _] = self.rgba(tri, x, y, derivs);
        let mut rgb = [r, g, b];
        if self.light.is_some() {
            let w = 1.0 / tri.plane(0, x, y);
            self.light(tri, x, y, w, &mut rgb);
        }
        rgb
    }

    /// Alpha at `(x, y)`, or `None` when the material's alpha test discards it.
    #[inline]
    pub fn alpha(&self, tri: &Tri, x: f32, y: f32, derivs: Option<(Vec2, Vec2)>) -> Option<f32> {
        let a = self.rgba(tri, x, y, derivs)[3];
        match self.alpha_cutoff {
            Some(cutoff) if a.is_nan() || a < cutoff => None,
            _ => Some(a),
        }
    }

    /// UV derivatives of a 2x2 quad whose top-left pixel is `(x, y)`, by finite differences
    /// between pixel centres (coarse derivatives, as hardware computes them). `None` when a
    /// centre lies beyond the triangle's horizon (1/W <= 0 there).
    #[inline]
    pub fn quad_derivatives(&self, tri: &Tri, x: i32, y: i32) -> Option<(Vec2, Vec2)> {
        let uv = |px: f32, py: f32| -> Option<Vec2> {
            let iw = tri.plane(0, px, py);
            (iw > 0.0).then(|| Vec2::new(tri.plane(1, px, py), tri.plane(2, px, py)) / iw)
        };
        let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
        let a = uv(cx, cy)?;
        let b = uv(cx + 1.0, cy)?;
        let c = uv(cx, cy + 1.0)?;
        Some((b - a, c - a))
    }
}
