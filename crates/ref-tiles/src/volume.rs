//! Bounding volumes: `box` (centre and three half-axes, in the tile's frame), `region`
//! (west, south, east, north in radians, min and max height in metres, WGS84: always in ECEF,
//! whatever the tile transform) and `sphere` (centre and radius, in the tile's frame).

use crate::geo;
use glam::{DMat4, DVec3};

/// A tile's bounding volume as written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Volume {
    /// Oriented box: centre and half-axes.
    Box {
        /// Centre.
        center: DVec3,
        /// The three half-axis vectors.
        half_axes: [DVec3; 3],
    },
    /// Geographic region (radians, metres).
    Region {
        /// West longitude.
        west: f64,
        /// South latitude.
        south: f64,
        /// East longitude (may be less than `west` across the antimeridian).
        east: f64,
        /// North latitude.
        north: f64,
        /// Minimum height.
        min_h: f64,
        /// Maximum height.
        max_h: f64,
    },
    /// Sphere.
    Sphere {
        /// Centre.
        center: DVec3,
        /// Radius.
        radius: f64,
    },
}

/// An axis-aligned box in metres (f64), as reports give bounds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Aabb {
    /// Smallest corner.
    pub min: [f64; 3],
    /// Largest corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// The box around points; `None` for none.
    pub fn from_points(points: impl IntoIterator<Item = DVec3>) -> Option<Aabb> {
        let mut it = points.into_iter();
        let first = it.next()?;
        let (lo, hi) = it.fold((first, first), |(lo, hi), p| (lo.min(p), hi.max(p)));
        Some(Aabb { min: lo.to_array(), max: hi.to_array() })
    }

    /// Whether `other` lies inside this box grown by `tolerance` on every side.
    pub fn contains(&self, other: &Aabb, tolerance: f64) -> bool {
        (0..3).all(|i| other.min[i] >= self.min[i] - tolerance && other.max[i] <= self.max[i] + tolerance)
    }

    /// The largest edge length.
    pub fn max_extent(&self) -> f64 {
        (0..3).map(|i| self.max[i] - self.min[i]).fold(0.0, f64::max)
    }
}

fn finite(values: &[f64]) -> Result<(), String> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(format!("element {i} is not a finite number")),
        None => Ok(()),
    }
}

impl Volume {
    /// `"box"`, `"region"` or `"sphere"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Volume::Box { .. } => "box",
            Volume::Region { .. } => "region",
            Volume::Sphere { .. } => "sphere",
        }
    }

    /// A box from its 12 numbers.
    pub fn from_box(v: &[f64]) -> Result<Volume, String> {
        if v.len() != 12 {
            return Err(format!("box has {} numbers, 12 expected (centre and three half-axes)", v.len()));
        }
        finite(v)?;
        let at = |i: usize| DVec3::new(v[i], v[i + 1], v[i + 2]);
        Ok(Volume::Box { center: at(0), half_axes: [at(3), at(6), at(9)] })
    }

    /// A region from its 6 numbers.
    pub fn from_region(v: &[f64]) -> Result<Volume, String> {
        if v.len() != 6 {
            return Err(format!(
                "region has {} numbers, 6 expected (west, south, east, north, min and max height)",
                v.len()
            ));
        }
        finite(v)?;
        let (west, south, east, north, min_h, max_h) = (v[0], v[1], v[2], v[3], v[4], v[5]);
        let pi = std::f64::consts::PI;
        if [west, east].iter().any(|l| l.abs() > pi + 1e-9) || [south, north].iter().any(|l| l.abs() > pi / 2.0 + 1e-9)
        {
            return Err(format!("region {v:?} is not in radians (longitudes within +-pi, latitudes within +-pi/2)"));
        }
        if south > north || min_h > max_h {
            return Err(format!("region {v:?}: south > north or minimum height > maximum height"));
        }
        Ok(Volume::Region { west, south, east, north, min_h, max_h })
    }

    /// A sphere from its 4 numbers.
    pub fn from_sphere(v: &[f64]) -> Result<Volume, String> {
        if v.len() != 4 {
            return Err(format!("sphere has {} numbers, 4 expected (centre and radius)", v.len()));
        }
        finite(v)?;
        if v[3] < 0.0 {
            return Err(format!("sphere radius {} is negative", v[3]));
        }
        Ok(Volume::Sphere { center: DVec3::new(v[0], v[1], v[2]), radius: v[3] })
    }

    fn region_span(west: f64, east: f64) -> f64 {
        if east >= west { east - west } else { east - west + std::f64::consts::TAU }
    }

    /// Sample points on the region's surface (a grid at both heights), in ECEF.
    fn region_points(&self) -> Vec<DVec3> {
        let Volume::Region { west, south, east, north, min_h, max_h } = *self else { return Vec::new() };
        let span = Self::region_span(west, east);
        const N: usize = 8;
        let mut out = Vec::with_capacity((N + 1) * (N + 1) * 2);
        for i in 0..=N {
            for j in 0..=N {
                let lon = west + span * i as f64 / N as f64;
                let lat = south + (north - south) * j as f64 / N as f64;
                for h in [min_h, max_h] {
                    out.push(geo::ecef_from_geodetic(lon, lat, h));
                }
            }
        }
        out
    }

    /// The centre, in the frame the volume is written in (ECEF for a region: the middle of its
    /// footprint at its minimum height).
    pub fn center(&self) -> DVec3 {
        match *self {
            Volume::Box { center, .. } | Volume::Sphere { center, .. } => center,
            Volume::Region { west, south, east, north, min_h, .. } => {
                let lon = west + Self::region_span(west, east) / 2.0;
                geo::ecef_from_geodetic(lon, (south + north) / 2.0, min_h)
            }
        }
    }

    /// The centre in the tileset frame, for a tile with `world_from_tile`.
    pub fn center_in_world(&self, world_from_tile: &DMat4) -> DVec3 {
        match self {
            Volume::Region { .. } => self.center(),
            _ => world_from_tile.transform_point3(self.center()),
        }
    }

    /// Axis-aligned bounds in the output frame `out_from_world`, for a tile with
    /// `world_from_tile` (not applied to regions, which are geographic). Regions are sampled
    /// on a 9 x 9 grid per height, so a region wider than a few kilometres may bulge slightly
    /// past its box (centimetres at 1 km).
    pub fn aabb(&self, out_from_world: &DMat4, world_from_tile: &DMat4) -> Aabb {
        let out_from_tile = *out_from_world * *world_from_tile;
        let points: Vec<DVec3> = match *self {
            Volume::Box { center, half_axes: [u, v, w] } => {
                let mut pts = Vec::with_capacity(8);
                for su in [-1.0, 1.0] {
                    for sv in [-1.0, 1.0] {
                        for sw in [-1.0, 1.0] {
                            pts.push(out_from_tile.transform_point3(center + u * su + v * sv + w * sw));
                        }
                    }
                }
                pts
            }
            Volume::Sphere { center, radius } => {
                let m = out_from_tile;
                let scale = [m.x_axis, m.y_axis, m.z_axis].iter().map(|c| c.truncate().length()).fold(0.0, f64::max);
                let c = m.transform_point3(center);
                let r = DVec3::splat(radius * scale);
                vec![c - r, c + r]
            }
            Volume::Region { .. } => {
                self.region_points().into_iter().map(|p| out_from_world.transform_point3(p)).collect()
            }
        };
        Aabb::from_points(points).unwrap_or(Aabb { min: [0.0; 3], max: [0.0; 3] })
    }

    /// The volume of implicit tile `(level, x, y, z)` of this root volume (`z` is used by
    /// octrees only). Spheres cannot be subdivided (the caller refuses them).
    pub fn subdivide(&self, level: u32, x: u64, y: u64, z: u64, octree: bool) -> Volume {
        let n = f64::from(level).exp2();
        let (fx, fy, fz) = (x as f64, y as f64, z as f64);
        match *self {
            Volume::Box { center, half_axes: [u, v, w] } => {
                let off = |f: f64| (2.0 * f + 1.0) / n - 1.0;
                let (w_off, w_half) = if octree { (w * off(fz), w / n) } else { (DVec3::ZERO, w) };
                Volume::Box { center: center + u * off(fx) + v * off(fy) + w_off, half_axes: [u / n, v / n, w_half] }
            }
            Volume::Region { west, south, east, north, min_h, max_h } => {
                let dlon = Self::region_span(west, east) / n;
                let dlat = (north - south) / n;
                let (lo_h, hi_h) = if octree {
                    let dh = (max_h - min_h) / n;
                    (min_h + dh * fz, min_h + dh * (fz + 1.0))
                } else {
                    (min_h, max_h)
                };
                let wrap = |l: f64| if l > std::f64::consts::PI { l - std::f64::consts::TAU } else { l };
                Volume::Region {
                    west: wrap(west + dlon * fx),
                    south: south + dlat * fy,
                    east: wrap(west + dlon * (fx + 1.0)),
                    north: south + dlat * (fy + 1.0),
                    min_h: lo_h,
                    max_h: hi_h,
                }
            }
            s @ Volume::Sphere { .. } => s,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn arrays_of_the_wrong_length_are_refused() {
        assert!(Volume::from_box(&[0.0; 11]).unwrap_err().contains("12 expected"));
        assert!(Volume::from_region(&[0.0; 5]).unwrap_err().contains("6 expected"));
        assert!(Volume::from_sphere(&[0.0; 3]).unwrap_err().contains("4 expected"));
        assert!(Volume::from_sphere(&[0.0, 0.0, 0.0, f64::NAN]).unwrap_err().contains("finite"));
        assert!(Volume::from_region(&[10.0, 0.0, 11.0, 0.1, 0.0, 1.0]).unwrap_err().contains("radians"));
    }

    #[test]
    fn quadtree_boxes_tile_their_parent() {
        let root = Volume::from_box(&[0.5, 0.5, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.1]).unwrap();
        let id = DMat4::IDENTITY;
        let child = root.subdivide(2, 3, 1, 0, false).aabb(&id, &id);
        assert_eq!(child.min, [0.75, 0.25, -0.1]);
        assert_eq!(child.max, [1.0, 0.5, 0.1]);
        let oct = root.subdivide(1, 0, 1, 1, true).aabb(&id, &id);
        assert_eq!((oct.min, oct.max), ([0.0, 0.5, 0.0], [0.5, 1.0, 0.1]));
    }

    #[test]
    fn region_children_split_longitude_and_latitude() {
        let root = Volume::from_region(&[-1.0, 0.5, -0.9, 0.6, 0.0, 10.0]).unwrap();
        let Volume::Region { west, south, east, north, .. } = root.subdivide(1, 1, 0, 0, false) else { panic!() };
        assert!((west + 0.95).abs() < 1e-12 && (east + 0.9).abs() < 1e-12);
        assert!((south - 0.5).abs() < 1e-12 && (north - 0.55).abs() < 1e-12);
    }
}
