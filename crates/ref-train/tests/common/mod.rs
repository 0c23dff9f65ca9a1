//! Small, fast configurations shared by the tests.

#![allow(dead_code)]

use ref_train::data::{
    CitiesConfig, DataConfig, JitterConfig, Pair, PairSource, SyntheticConfig, TintConfig, ViewConfig, encode_flow_npy,
};

/// A 300 m city with 64 px textures, 128x96 renders cropped to 96x96, flown at 40-60 m: the
/// same ground sampling per pixel as the default (256x192 at 80-160 m), a fraction of the cost.
pub fn small() -> DataConfig {
    DataConfig {
        cities: CitiesConfig { seeds: vec![5, 6], size_m: 300.0, texture_px: 64, ..CitiesConfig::default() },
        view: ViewConfig {
            render_width: 128,
            render_height: 96,
            crop_width: 96,
            crop_height: 96,
            altitude_min_m: 40.0,
            altitude_max_m: 60.0,
            ..ViewConfig::default()
        },
        ..DataConfig::default()
    }
}

/// [`small`] without any photometric change (no tint, no jitter).
pub fn clean() -> DataConfig {
    DataConfig {
        tint: TintConfig { enabled: false, ..TintConfig::default() },
        synthetic: SyntheticConfig {
            jitter: JitterConfig { enabled: false, ..JitterConfig::default() },
            ..SyntheticConfig::default()
        },
        ..small()
    }
}

pub fn source(config: DataConfig, seed: u64) -> PairSource {
    PairSource::new(config, seed).unwrap_or_else(|e| panic!("{e}"))
}

pub fn pair(source: &PairSource, index: u64) -> Pair {
    source.pair(index).unwrap_or_else(|e| panic!("pair {index}: {e}"))
}

/// The pair's bytes: both images and the flow as written (NaN canonical), for comparisons.
pub fn bytes(p: &Pair) -> Vec<u8> {
    let mut out = p.a.data.clone();
    out.extend_from_slice(&p.b.data);
    out.extend(encode_flow_npy(&p.flow, p.a.width, p.a.height));
    out
}

/// The flow shifted by `(dx, dy)` pixels.
pub fn shifted(flow: &[[f32; 2]], dx: f32, dy: f32) -> Vec<[f32; 2]> {
    flow.iter().map(|f| [f[0] + dx, f[1] + dy]).collect()
}
