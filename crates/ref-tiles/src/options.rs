//! [`TilesOptions`]: which tiles are selected, into which frame, within which limits.

use crate::TilesError;

/// Which frame the scene is expressed in (see the crate docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameMode {
    /// Local east-north-up at the root volume's centre when the tileset is georeferenced (its
    /// root volume is a `region`, or its centre lies 5,000-7,000 km from the origin, as ECEF
    /// positions do); the tileset's own frame otherwise.
    #[default]
    Auto,
    /// Always re-centre to east-north-up at the root's centre (the tileset is ECEF).
    Enu,
    /// Never: keep the tileset's frame (only turned from Z-up to Y-up).
    Tileset,
}

/// Tile selection and limits. Selection follows Cesium's screen-space error: a tile is
/// refined while `geometricError * focal_px / distance_m > max_sse_px`, with
/// `focal_px = image_width_px / (2 tan(fov_x / 2))` (square pixels, so the vertical focal
/// length is the same: Cesium's `height / (2 tan(fov_y / 2))`). The distance is one number for
/// every tile: the drone's altitude above the content, as if it flew over each tile.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TilesOptions {
    /// Camera image width in pixels.
    pub image_width_px: u32,
    /// Camera image height in pixels (reported; the focal length follows from the width).
    pub image_height_px: u32,
    /// Horizontal field of view in degrees (as `ref_rig::CameraModel::fov_x_deg`).
    pub fov_x_deg: f64,
    /// Distance from the camera to the content in metres: the drone's altitude above it.
    pub distance_m: f64,
    /// Largest screen-space error in pixels a selected tile may have (Cesium's default 16).
    pub max_sse_px: f64,
    /// Ignore the screen-space error and refine every tile that has children: every leaf
    /// (REPLACE) or every content down to the deepest (ADD).
    pub finest: bool,
    /// Most tile contents selected (checked before any content is read).
    pub max_tiles: usize,
    /// Most tiles visited while selecting (implicit trees can be huge).
    pub max_visited_tiles: usize,
    /// Most triangles in the scene, instances included.
    pub max_triangles: usize,
    /// Largest tileset JSON or subtree file read, in bytes.
    pub max_json_bytes: u64,
    /// Largest tile content file (b3dm, i3dm, glb, ...) read, in bytes.
    pub max_content_bytes: u64,
    /// Output frame.
    pub frame: FrameMode,
}

impl Default for TilesOptions {
    /// The product's default camera (`ref_rig::CameraModel::default()`: 640 x 480, 77.32
    /// degrees horizontal) at 100 m, Cesium's 16 px.
    fn default() -> Self {
        Self {
            image_width_px: 640,
            image_height_px: 480,
            fov_x_deg: 77.3196,
            distance_m: 100.0,
            max_sse_px: 16.0,
            finest: false,
            max_tiles: 10_000,
            max_visited_tiles: 1_000_000,
            max_triangles: 100_000_000,
            max_json_bytes: 64 << 20,
            max_content_bytes: 1 << 30,
            frame: FrameMode::Auto,
        }
    }
}

impl TilesOptions {
    /// Focal length in pixels.
    pub fn focal_px(&self) -> f64 {
        f64::from(self.image_width_px) / 2.0 / (self.fov_x_deg.to_radians() / 2.0).tan()
    }

    /// The screen-space error in pixels of a geometric error at [`TilesOptions::distance_m`].
    pub fn sse_px(&self, geometric_error_m: f64) -> f64 {
        geometric_error_m * self.focal_px() / self.distance_m
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), TilesError> {
        let bad = |field: &'static str, problem: String| Err(TilesError::Options { field, problem });
        if self.image_width_px == 0 {
            return bad("image_width_px", "must be positive".into());
        }
        if self.image_height_px == 0 {
            return bad("image_height_px", "must be positive".into());
        }
        if !(self.fov_x_deg > 0.0 && self.fov_x_deg < 180.0) {
            return bad("fov_x_deg", format!("{} is not in (0, 180)", self.fov_x_deg));
        }
        if !(self.distance_m.is_finite() && self.distance_m > 0.0) {
            return bad("distance_m", format!("{} must be a positive number of metres", self.distance_m));
        }
        if !(self.max_sse_px.is_finite() && self.max_sse_px > 0.0) {
            return bad("max_sse_px", format!("{} must be positive", self.max_sse_px));
        }
        if self.max_tiles == 0 || self.max_visited_tiles == 0 {
            return bad("max_tiles", "tile caps must be positive".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sse_is_cesiums_formula() {
        let o = TilesOptions { image_width_px: 1000, fov_x_deg: 90.0, distance_m: 50.0, ..TilesOptions::default() };
        // focal = 500 px; 16 px at 50 m is a 1.6 m error.
        assert!((o.sse_px(1.6) - 16.0).abs() < 1e-9);
        assert!(TilesOptions { distance_m: 0.0, ..o.clone() }.validate().is_err());
        assert!(o.validate().is_ok());
    }
}
