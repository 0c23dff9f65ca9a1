//! What a render returns.

use serde::Serialize;

/// Counters of one render (deterministic; they do not depend on the thread count).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FrameStats {
    /// Chunks in the scene.
    pub chunks: u64,
    /// Chunks whose bounds touched the view frustum.
    pub chunks_drawn: u64,
    /// Triangles in the drawn chunks.
    pub triangles_submitted: u64,
    /// Triangles that needed clipping against the near, far or guard-band planes.
    pub triangles_clipped: u64,
    /// Triangles set up for rasterisation (after rejection, culling and clipping).
    pub triangles_rasterised: u64,
    /// Samples covered by some triangle (before the depth test).
    pub samples_covered: u64,
    /// Shader invocations (per pixel and triangle with MSAA, per sample with SSAA).
    pub shader_invocations: u64,
}

impl FrameStats {
    /// Adds `o`'s counters to these.
    pub fn add(&mut self, o: &FrameStats) {
        self.chunks += o.chunks;
        self.chunks_drawn += o.chunks_drawn;
        self.triangles_submitted += o.triangles_submitted;
        self.triangles_clipped += o.triangles_clipped;
        self.triangles_rasterised += o.triangles_rasterised;
        self.samples_covered += o.samples_covered;
        self.shader_invocations += o.shader_invocations;
    }
}

/// One rendered view. Buffers are row-major, top row first, `width * height` pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// 8-bit sRGB colour, 3 bytes per pixel: the samples averaged in linear light.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis in metres (camera-frame z) of the surface the pixel shows;
    /// `0.0` where the pixel shows sky. Not averaged across edges: it is the depth of the
    /// pixel's representative sample (see [`Frame::mesh_id`]).
    pub depth_m: Vec<f32>,
    /// Index of the source scene mesh plus one (0 = sky) of the pixel's representative sample:
    /// the mesh covering most of the pixel's samples (ties: the nearest, then the first sample).
    pub mesh_id: Vec<u32>,
    /// Material index plus one (0 = sky) of the same sample.
    pub material_id: Vec<u32>,
    /// Linear-light RGB, 3 floats per pixel: the samples' average before clamping and sRGB
    /// encoding (so values above 1 survive for a downstream camera or exposure model; `rgb` is
    /// its exactly rounded encoding). Only when asked for ([`crate::Illumination::keep_linear`]).
    pub linear_rgb: Option<Vec<f32>>,
    /// Counters.
    pub stats: FrameStats,
}

impl Frame {
    /// Colour at `(x, y)`; `None` outside.
    pub fn rgb_at(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        let i = self.index(x, y)? * 3;
        Some([self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]])
    }

    /// Depth at `(x, y)` in metres, `None` outside the image or where the pixel shows sky.
    pub fn depth_at(&self, x: u32, y: u32) -> Option<f32> {
        self.depth_m.get(self.index(x, y)?).copied().filter(|&d| d > 0.0)
    }

    fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }
}
