//! Binning: which triangles touch which screen tile, in submission order.

use crate::setup::{SUBPIXEL, Tri};

/// Screen tiling of one view.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tiling {
    pub tile_px: i32,
    pub tiles_x: i32,
    pub tiles_y: i32,
    pub width: i32,
    pub height: i32,
}

impl Tiling {
    pub fn new(width: u32, height: u32, tile_px: u32) -> Tiling {
        let t = tile_px as i32;
        Tiling {
            tile_px: t,
            tiles_x: (width as i32 + t - 1) / t,
            tiles_y: (height as i32 + t - 1) / t,
            width: width as i32,
            height: height as i32,
        }
    }

    pub fn count(&self) -> usize {
        (self.tiles_x * self.tiles_y) as usize
    }

    /// Pixel rectangle (x0, y0, width, height) of tile `i`.
    pub fn rect(&self, i: usize) -> (i32, i32, i32, i32) {
        let (tx, ty) = (i as i32 % self.tiles_x, i as i32 / self.tiles_x);
        let (x0, y0) = (tx * self.tile_px, ty * self.tile_px);
        (x0, y0, self.tile_px.min(self.width - x0), self.tile_px.min(self.height - y0))
    }
}

/// For every tile, the indices of the triangles that may cover it, in order. A triangle
/// spanning several tiles is tested against each tile's rectangle with its edge functions,
/// so long thin triangles are not binned into tiles their bounding box merely crosses.
pub(crate) fn bin(tris: &[Tri], tiling: &Tiling) -> Vec<Vec<u32>> {
    let mut bins = vec![Vec::new(); tiling.count()];
    let t = tiling.tile_px;
    for (i, tri) in tris.iter().enumerate() {
        let [x0, y0, x1, y1] = tri.bbox;
        let (tx0, ty0) = (x0 / t, y0 / t);
        let (tx1, ty1) = ((x1 - 1) / t, (y1 - 1) / t);
        if tx0 == tx1 && ty0 == ty1 {
            bins[(ty0 * tiling.tiles_x + tx0) as usize].push(i as u32);
            continue;
        }
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let (rx0, ry0) = (i64::from(tx * t) * SUBPIXEL, i64::from(ty * t) * SUBPIXEL);
                let (rx1, ry1) = (i64::from((tx + 1) * t) * SUBPIXEL, i64::from((ty + 1) * t) * SUBPIXEL);
                let outside = tri.edges.iter().any(|&[a, b, c]| {
                    let x = if a > 0 { rx1 } else { rx0 };
                    let y = if b > 0 { ry1 } else { ry0 };
                    a * x + b * y + c < 0
                });
                if !outside {
                    bins[(ty * tiling.tiles_x + tx) as usize].push(i as u32);
                }
            }
        }
    }
    bins
}
