//! A top-down height map of a scene: the highest surface and an estimate of the ground in
//! square cells, rendered by the rasteriser from far above with a nadir camera.

use glam::{DVec3, Vec3};
use ref_raster::{Camera, Frame, RasterConfig, RasterScene, render};
use ref_scene::Bounds;

use crate::CaptureError;

/// A nadir camera that sees all of `bounds` from far above (20 scene sizes up, so the view is
/// nearly orthographic): image x along world +X, image y along world +Z (image top = -Z), the
/// longer horizontal side of the bounds mapped to `max_side_px` pixels.
pub fn top_down_camera(bounds: &Bounds, max_side_px: u32) -> Camera {
    let size = bounds.size().as_dvec3();
    let centre = bounds.center().as_dvec3();
    let side = size.x.max(size.z).max(1e-3);
    let max_side = f64::from(max_side_px.max(1));
    let width = ((size.x / side * max_side).round() as u32).max(1);
    let height = ((size.z / side * max_side).round() as u32).max(1);
    let distance = 20.0 * side.max(size.y);
    let eye = DVec3::new(centre.x, f64::from(bounds.min.y) + distance, centre.z);
    // The ground plane (bounds.min.y) fills the image exactly.
    let focal_px = f64::from(width) * distance / size.x.max(1e-3);
    let mut camera = Camera::pinhole(width, height, focal_px, Camera::nadir_pose(eye, 0.0));
    camera.fy_px = f64::from(height) * distance / size.z.max(1e-3);
    camera.near_m = (distance - size.y.max(0.0) - 1.0).max(0.1);
    camera.far_m = distance + 1.0;
    camera
}

/// Heights of the scene's top surface and of the ground, in square cells over the bounds.
#[derive(Clone, Debug)]
pub struct SurfaceMap {
    /// World x of the left edge of cell column 0, metres.
    pub origin_x: f64,
    /// World z of the top edge of cell row 0, metres.
    pub origin_z: f64,
    /// Cell size, metres.
    pub cell_m: f64,
    /// Columns (along +X).
    pub nx: usize,
    /// Rows (along +Z).
    pub nz: usize,
    /// Highest surface per cell (world y, metres); NaN where nothing is below.
    pub top_y: Vec<f32>,
    /// Ground per cell: the lowest top surface within `ground_radius_m` (so roofs, trees and
    /// cars are looked through); NaN where nothing is near.
    pub ground_y: Vec<f32>,
    /// Radius of the ground filter, metres.
    pub ground_radius_m: f64,
    /// Texture seen from above per cell: the magnitude of the luminance gradient of the
    /// top-down colour render (sRGB luminance in 0..1 per cell, central differences); 0 where
    /// nothing or only one side is covered. What a local-feature detector has to work with
    /// at the map's scale: near 0 over water, bare void and flat paint.
    pub texture: Vec<f32>,
}

/// Cell size of the height map capture and training use, metres.
pub const SURFACE_CELL_M: f64 = 1.0;
/// Radius of the ground filter capture and training use, metres (wider than the widest roof).
pub const GROUND_RADIUS_M: f64 = 30.0;

impl SurfaceMap {
    /// The map every capture uses: [`SURFACE_CELL_M`] cells, [`GROUND_RADIUS_M`] ground filter.
    pub fn for_scene(scene: &RasterScene, bounds: &Bounds) -> Result<SurfaceMap, CaptureError> {
        SurfaceMap::new(scene, bounds, SURFACE_CELL_M, GROUND_RADIUS_M)
    }

    /// Renders the map: cells of about `cell_m` metres (at most 4096 per side), ground
    /// filter radius `ground_radius_m`.
    pub fn new(
        scene: &RasterScene,
        bounds: &Bounds,
        cell_m: f64,
        ground_radius_m: f64,
    ) -> Result<SurfaceMap, CaptureError> {
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(CaptureError::invalid("surface map", format!("cell size {cell_m} m must be positive")));
        }
        SurfaceMap::render_with(bounds, cell_m, ground_radius_m, |camera, config| Ok(render(scene, camera, config)?))
    }

    /// [`SurfaceMap::new`] with the top-down view drawn by `draw` (given the camera and the
    /// rasteriser settings: one sample per pixel), for a scene that is not whole in memory.
    pub fn render_with(
        bounds: &Bounds,
        cell_m: f64,
        ground_radius_m: f64,
        draw: impl FnOnce(&Camera, &RasterConfig) -> Result<Frame, CaptureError>,
    ) -> Result<SurfaceMap, CaptureError> {
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(CaptureError::invalid("surface map", format!("cell size {cell_m} m must be positive")));
        }
        let size = bounds.size().as_dvec3();
        let side = size.x.max(size.z);
        let px = ((side / cell_m).ceil() as u32).clamp(16, 4096);
        let camera = top_down_camera(bounds, px);
        let config = RasterConfig { samples: 1, ..RasterConfig::default() };
        let frame = draw(&camera, &config)?;
        let eye_y = camera.world_from_camera.translation.y;
        let top_y: Vec<f32> =
            frame.depth_m.iter().map(|&d| if d > 0.0 { (eye_y - f64::from(d)) as f32 } else { f32::NAN }).collect();
        let (nx, nz) = (camera.width as usize, camera.height as usize);
        let cell_x = size.x / nx as f64;
        let cell_z = size.z / nz as f64;
        let cell = cell_x.max(cell_z);
        let radius_cells = (ground_radius_m / cell).round().max(0.0) as usize;
        let ground_y = min_filter(&top_y, nx, nz, radius_cells);
        let texture = gradient_magnitude(&frame.rgb, &top_y, nx, nz);
        Ok(SurfaceMap {
            origin_x: f64::from(bounds.min.x),
            origin_z: f64::from(bounds.min.z),
            cell_m: cell,
            nx,
            nz,
            top_y,
            ground_y,
            ground_radius_m,
            texture,
        })
    }

    fn cell(&self, x: f64, z: f64) -> Option<usize> {
        let i = ((x - self.origin_x) / self.cell_m).floor();
        let j = ((z - self.origin_z) / self.cell_m).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.nx && (j as usize) < self.nz)
            .then(|| j as usize * self.nx + i as usize)
    }

    /// Ground height below `(x, z)`; `None` outside the map or where nothing is near.
    pub fn ground(&self, x: f64, z: f64) -> Option<f64> {
        self.cell(x, z).map(|c| f64::from(self.ground_y[c])).filter(|v| v.is_finite())
    }

    /// Highest surface within `radius_m` of `(x, z)`; `None` if there is none.
    pub fn top_within(&self, x: f64, z: f64, radius_m: f64) -> Option<f64> {
        let r = (radius_m / self.cell_m).ceil() as i64;
        let ci = ((x - self.origin_x) / self.cell_m).floor() as i64;
        let cj = ((z - self.origin_z) / self.cell_m).floor() as i64;
        let mut best: Option<f64> = None;
        for j in (cj - r).max(0)..=(cj + r).min(self.nz as i64 - 1) {
            for i in (ci - r).max(0)..=(ci + r).min(self.nx as i64 - 1) {
                let v = f64::from(self.top_y[j as usize * self.nx + i as usize]);
                if v.is_finite() {
                    best = Some(best.map_or(v, |b| b.max(v)));
                }
            }
        }
        best
    }

    /// The lowest surface of the whole map (world y, metres); infinite for an empty map.
    pub fn lowest_y(&self) -> f64 {
        f64::from(self.top_y.iter().copied().filter(|v| v.is_finite()).fold(f32::INFINITY, f32::min))
    }

    /// Whether the cell under `(x, z)` shows any surface.
    pub fn covered(&self, x: f64, z: f64) -> bool {
        self.cell(x, z).is_some_and(|c| self.top_y[c].is_finite())
    }

    /// World point at the centre of cell `(i, j)` on the top surface (NaN height if empty).
    pub fn cell_centre(&self, i: usize, j: usize) -> Vec3 {
        let x = self.origin_x + (i as f64 + 0.5) * self.cell_m;
        let z = self.origin_z + (j as f64 + 0.5) * self.cell_m;
        Vec3::new(x as f32, self.top_y[j * self.nx + i], z as f32)
    }
}

/// Luminance gradient magnitude per pixel of an sRGB image (central differences, in luminance
/// units per pixel), 0 where the pixel or a neighbour used shows nothing (`top_y` NaN).
fn gradient_magnitude(rgb: &[u8], top_y: &[f32], nx: usize, nz: usize) -> Vec<f32> {
    let lum: Vec<f32> = rgb
        .chunks_exact(3)
        .map(|p| (0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2])) / 255.0)
        .collect();
    let mut out = vec![0.0f32; nx * nz];
    if lum.len() != nx * nz {
        return out;
    }
    for j in 1..nz.saturating_sub(1) {
        for i in 1..nx.saturating_sub(1) {
            let k = j * nx + i;
            let used = [k, k - 1, k + 1, k - nx, k + nx];
            if used.iter().all(|&c| top_y[c].is_finite()) {
                let gx = 0.5 * (lum[k + 1] - lum[k - 1]);
                let gz = 0.5 * (lum[k + nx] - lum[k - nx]);
                out[k] = gx.hypot(gz);
            }
        }
    }
    out
}

/// Separable sliding-window minimum over a square of side `2r + 1`, NaN treated as missing.
fn min_filter(v: &[f32], nx: usize, nz: usize, r: usize) -> Vec<f32> {
    let line_min = |line: &[f32]| -> Vec<f32> {
        let n = line.len();
        let mut out = vec![f32::NAN; n];
        let mut deque: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
        let mut next = 0usize;
        for (i, o) in out.iter_mut().enumerate() {
            while next < n && next <= i + r {
                let x = line[next];
                if x.is_finite() {
                    while deque.back().is_some_and(|&b| line[b] >= x) {
                        deque.pop_back();
                    }
                    deque.push_back(next);
                }
                next += 1;
            }
            while deque.front().is_some_and(|&f| f + r < i) {
                deque.pop_front();
            }
            if let Some(&f) = deque.front() {
                *o = line[f];
            }
        }
        out
    };
    let mut rows = Vec::with_capacity(v.len());
    for row in v.chunks(nx) {
        rows.extend(line_min(row));
    }
    let mut out = vec![f32::NAN; v.len()];
    let mut column = vec![0.0f32; nz];
    for i in 0..nx {
        for (j, c) in column.iter_mut().enumerate() {
            *c = rows[j * nx + i];
        }
        for (j, m) in line_min(&column).into_iter().enumerate() {
            out[j * nx + i] = m;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_filter_matches_brute_force_and_skips_missing() {
        let (nx, nz) = (9, 7);
        let v: Vec<f32> = (0..nx * nz).map(|k| if k % 11 == 3 { f32::NAN } else { ((k * 37) % 17) as f32 }).collect();
        for r in 0..4 {
            let fast = min_filter(&v, nx, nz, r);
            for j in 0..nz {
                for i in 0..nx {
                    let mut m = f32::INFINITY;
                    for jj in j.saturating_sub(r)..=(j + r).min(nz - 1) {
                        for ii in i.saturating_sub(r)..=(i + r).min(nx - 1) {
                            let x = v[jj * nx + ii];
                            if x.is_finite() {
                                m = m.min(x);
                            }
                        }
                    }
                    let got = fast[j * nx + i];
                    assert!(got == m || (got.is_nan() && m.is_infinite()), "r {r} ({i},{j}): {got} vs {m}");
                }
            }
        }
    }
}
