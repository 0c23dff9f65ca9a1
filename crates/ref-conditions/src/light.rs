//! The light of a flight: the sun (from angles or from a place, a date and a time) and the sky.

use serde::{Deserialize, Serialize};

use crate::{ConditionsError, range};

/// How surfaces are lit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LightModel {
    /// Textures show their own colour (what the renderer did before conditions existed).
    #[default]
    Unlit,
    /// Textures are albedo, lit by the sun (Lambert, cast shadows) and the sky (ambient).
    Sun,
}

/// Whether a scene is shaded by the light.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shading {
    /// The procedural city is shaded; scene files are not: photogrammetry textures have their
    /// light baked in, so for them only the camera and the air change between flights.
    #[default]
    Auto,
    /// Shade every scene.
    On,
    /// Shade none.
    Off,
}

/// Where the sun is: either `azimuth_deg` and `elevation_deg`, or `latitude_deg`,
/// `day_of_year` and `solar_time_h` (local apparent solar time), from which
/// [`solar_position`] computes them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunPosition {
    /// Azimuth from north towards east, degrees, 0 to 360.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_deg: Option<f64>,
    /// Elevation above the horizon, degrees, 1 to 90.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f64>,
    /// Latitude, degrees north, -89 to 89.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latitude_deg: Option<f64>,
    /// Day of the year, 1 to 366.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub day_of_year: Option<f64>,
    /// Local apparent solar time, hours, 0 to 24 (12 = solar noon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solar_time_h: Option<f64>,
}

impl SunPosition {
    /// The sun at fixed angles.
    pub fn angles(azimuth_deg: f64, elevation_deg: f64) -> SunPosition {
        SunPosition {
            azimuth_deg: Some(azimuth_deg),
            elevation_deg: Some(elevation_deg),
            latitude_deg: None,
            day_of_year: None,
            solar_time_h: None,
        }
    }

    /// The sun of a place and time.
    pub fn solar(latitude_deg: f64, day_of_year: f64, solar_time_h: f64) -> SunPosition {
        SunPosition {
            azimuth_deg: None,
            elevation_deg: None,
            latitude_deg: Some(latitude_deg),
            day_of_year: Some(day_of_year),
            solar_time_h: Some(solar_time_h),
        }
    }

    /// `(azimuth_deg, elevation_deg)`, checked; errors name the field under `prefix`.
    pub fn resolve(&self, prefix: &str) -> Result<(f64, f64), ConditionsError> {
        let f = |n: &str| format!("{prefix}.{n}");
        let (az, el) =
            match (self.azimuth_deg, self.elevation_deg, self.latitude_deg, self.day_of_year, self.solar_time_h) {
                (Some(az), Some(el), None, None, None) => {
                    range(&f("azimuth_deg"), az, 0.0, 360.0)?;
                    (az, el)
                }
                (None, None, Some(lat), Some(day), Some(t)) => {
                    range(&f("latitude_deg"), lat, -89.0, 89.0)?;
                    range(&f("day_of_year"), day, 1.0, 366.0)?;
                    range(&f("solar_time_h"), t, 0.0, 24.0)?;
                    solar_position(lat, day, t)
                }
                _ => {
                    return Err(ConditionsError::Value {
                        field: prefix.into(),
                        problem:
                            "give either azimuth_deg and elevation_deg, or latitude_deg, day_of_year and solar_time_h"
                                .into(),
                    });
                }
            };
        if !(el.is_finite() && (1.0..=90.0).contains(&el)) {
            return Err(ConditionsError::Value {
                field: f("elevation_deg"),
                problem: format!("the sun is at {el:.2} degrees: it must be 1 to 90 degrees above the horizon"),
            });
        }
        Ok((az, el))
    }
}

/// The sun's azimuth (from north towards east) and elevation in degrees, for a latitude, a
/// day of the year and a local apparent solar time. Declination by Cooper's formula
/// (`23.44 sin(360 (284 + n) / 365)`, within about 1 degree of the ephemeris), hour angle
/// 15 degrees per hour from solar noon; no refraction.
pub fn solar_position(latitude_deg: f64, day_of_year: f64, solar_time_h: f64) -> (f64, f64) {
    let decl = (23.44f64).to_radians() * ((360.0 * (284.0 + day_of_year) / 365.0).to_radians()).sin();
    let hour = (15.0 * (solar_time_h - 12.0)).to_radians();
    let lat = latitude_deg.to_radians();
    // Direction to the sun in east, north, up.
    let east = -decl.cos() * hour.sin();
    let north = decl.sin() * lat.cos() - decl.cos() * hour.cos() * lat.sin();
    let up = decl.sin() * lat.sin() + decl.cos() * hour.cos() * lat.cos();
    let az = east.atan2(north).to_degrees().rem_euclid(360.0);
    (az, up.clamp(-1.0, 1.0).asin().to_degrees())
}

/// The light of one flight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Light {
    /// Unlit (textures as they are) or lit by the sun.
    pub model: LightModel,
    /// Which scenes the sun shades.
    pub shading: Shading,
    /// Where the sun is.
    pub sun: SunPosition,
    /// Sun irradiance on a surface facing it, relative to display white (a white surface
    /// facing the sun, unshadowed, reaches `sun_intensity + sky_intensity` before exposure),
    /// 0 to 20.
    pub sun_intensity: f32,
    /// Colour of the sunlight, linear RGB, each 0 to 2 (multiplies the intensity).
    pub sun_colour_rgb: [f32; 3],
    /// Sky (ambient) irradiance relative to display white, 0 to 20.
    pub sky_intensity: f32,
    /// Colour of the skylight, linear RGB, each 0 to 2.
    pub sky_colour_rgb: [f32; 3],
    /// Whether the sun casts shadows.
    pub shadows: bool,
}

impl Default for Light {
    fn default() -> Self {
        Self {
            model: LightModel::Unlit,
            shading: Shading::Auto,
            sun: SunPosition::angles(135.0, 45.0),
            sun_intensity: 0.85,
            sun_colour_rgb: [1.0, 0.97, 0.92],
            sky_intensity: 0.3,
            sky_colour_rgb: [0.82, 0.9, 1.0],
            shadows: true,
        }
    }
}

impl Light {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ConditionsError> {
        let f = |n: &str| format!("{prefix}.{n}");
        self.sun.resolve(&f("sun"))?;
        range(&f("sun_intensity"), f64::from(self.sun_intensity), 0.0, 20.0)?;
        range(&f("sky_intensity"), f64::from(self.sky_intensity), 0.0, 20.0)?;
        for (name, rgb) in [("sun_colour_rgb", self.sun_colour_rgb), ("sky_colour_rgb", self.sky_colour_rgb)] {
            for (c, v) in ["r", "g", "b"].iter().zip(rgb) {
                range(&f(&format!("{name}.{c}")), f64::from(v), 0.0, 2.0)?;
            }
        }
        Ok(())
    }

    /// Unit direction towards the sun in the world frame (Y up, +X east, -Z north).
    pub fn direction_to_sun(&self) -> Result<[f64; 3], ConditionsError> {
        let (az, el) = self.sun.resolve("light.sun")?;
        let (az, el) = (az.to_radians(), el.to_radians());
        Ok([az.sin() * el.cos(), el.sin(), -az.cos() * el.cos()])
    }

    /// Whether a scene is shaded: `procedural` says whether it is the procedural city.
    pub fn shades(&self, procedural: bool) -> bool {
        self.model == LightModel::Sun
            && match self.shading {
                Shading::Auto => procedural,
                Shading::On => true,
                Shading::Off => false,
            }
    }

    /// Linear RGB of the sun and of the sky.
    pub fn sun_and_sky_rgb(&self) -> ([f32; 3], [f32; 3]) {
        (self.sun_colour_rgb.map(|c| c * self.sun_intensity), self.sky_colour_rgb.map(|c| c * self.sky_intensity))
    }
}
