//! WGS84 geodesy in f64: geodetic <-> ECEF, and local east-north-up frames (as Cesium's
//! `Transforms.eastNorthUpToFixedFrame`: up is the ellipsoid normal).

use glam::{DMat3, DMat4, DVec3};

/// WGS84 semi-major axis, metres.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
const E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// ECEF position of longitude, latitude (radians) and ellipsoidal height (metres).
pub fn ecef_from_geodetic(lon_rad: f64, lat_rad: f64, height_m: f64) -> DVec3 {
    let (sin_lat, cos_lat) = lat_rad.sin_cos();
    let (sin_lon, cos_lon) = lon_rad.sin_cos();
    let n = WGS84_A_M / (1.0 - E2 * sin_lat * sin_lat).sqrt();
    DVec3::new(
        (n + height_m) * cos_lat * cos_lon,
        (n + height_m) * cos_lat * sin_lon,
        (n * (1.0 - E2) + height_m) * sin_lat,
    )
}

/// `(lon_rad, lat_rad, height_m)` of an ECEF position (fixed-point iteration; micrometre
/// accurate near the surface).
pub fn geodetic_from_ecef(p: DVec3) -> (f64, f64, f64) {
    let lon = p.y.atan2(p.x);
    let r_xy = p.x.hypot(p.y);
    let mut lat = p.z.atan2(r_xy * (1.0 - E2));
    let mut height = 0.0;
    for _ in 0..8 {
        let sin_lat = lat.sin();
        let n = WGS84_A_M / (1.0 - E2 * sin_lat * sin_lat).sqrt();
        height = r_xy * lat.cos() + p.z * sin_lat - WGS84_A_M * (1.0 - E2 * sin_lat * sin_lat).sqrt();
        lat = p.z.atan2(r_xy * (1.0 - E2 * n / (n + height)));
    }
    (lon, lat, height)
}

/// The rotation whose columns are east, north and up (ECEF directions) at a longitude and
/// latitude.
pub fn ecef_from_enu_rotation(lon_rad: f64, lat_rad: f64) -> DMat3 {
    let (sin_lat, cos_lat) = lat_rad.sin_cos();
    let (sin_lon, cos_lon) = lon_rad.sin_cos();
    let east = DVec3::new(-sin_lon, cos_lon, 0.0);
    let north = DVec3::new(-sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat);
    let up = DVec3::new(cos_lat * cos_lon, cos_lat * sin_lon, sin_lat);
    DMat3::from_cols(east, north, up)
}

/// `ecef_from_enu` at an ECEF point: the local east-north-up frame with its origin there.
pub fn ecef_from_enu(origin_in_ecef: DVec3) -> DMat4 {
    let (lon, lat, _) = geodetic_from_ecef(origin_in_ecef);
    let r = ecef_from_enu_rotation(lon, lat);
    DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), origin_in_ecef.extend(1.0))
}

/// Whether a point is plausibly on or near the Earth's surface in ECEF (between 5,000 km and
/// 7,000 km from the centre): a georeferenced tileset rather than a local one.
pub fn looks_like_ecef(p: DVec3) -> bool {
    let r = p.length();
    (5.0e6..7.0e6).contains(&r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_round_trip_is_exact_to_micrometres() {
        for (lon, lat, h) in [(-1.3197, 0.6988, 10.0), (0.0, 0.0, 0.0), (2.5, -1.2, 8000.0), (-3.0, 1.5, -50.0)] {
            let p = ecef_from_geodetic(lon, lat, h);
            let (lon2, lat2, h2) = geodetic_from_ecef(p);
            assert!(
                (lon - lon2).abs() < 1e-12 && (lat - lat2).abs() < 1e-12 && (h - h2).abs() < 1e-6,
                "{lon} {lat} {h}"
            );
        }
    }

    #[test]
    fn enu_up_is_the_ellipsoid_normal_and_the_frame_is_right_handed() {
        let p = ecef_from_geodetic(-1.3197, 0.6988, 0.0);
        let m = ecef_from_enu(p);
        let up = m.z_axis.truncate();
        let higher = ecef_from_geodetic(-1.3197, 0.6988, 100.0);
        assert!(((higher - p) / 100.0 - up).length() < 1e-9);
        assert!((m.x_axis.truncate().cross(m.y_axis.truncate()) - up).length() < 1e-12);
        assert!(looks_like_ecef(p) && !looks_like_ecef(DVec3::new(1.0, 2.0, 3.0)));
    }
}
