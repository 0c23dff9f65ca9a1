#![allow(clippy::unwrap_used)]

use super::*;
use std::path::Path;

#[test]
fn every_preset_is_valid_and_identical_is_plain() {
    let all = presets();
    assert!(all.len() >= 10);
    for p in &all {
        p.reference.validate("reference").unwrap_or_else(|e| panic!("{}: {e}", p.name));
        p.query.validate("query").unwrap_or_else(|e| panic!("{}: {e}", p.name));
        assert_eq!(p.query.name, format!("{}/query", p.name));
    }
    let names: std::collections::BTreeSet<_> = all.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names.len(), all.len(), "names are unique");
    let id = find("identical").unwrap();
    assert!(id.reference.renders_plain() && id.query.renders_plain());
    assert!(id.reference.same_images(&id.query));
    assert!(id.query.viewpoint.is_planned());
    // Every preset but identical and lit changes something for the queries.
    for p in all.iter().filter(|p| p.name != "identical" && p.name != "lit") {
        assert!(!p.reference.same_images(&Conditions { seed: p.reference.seed, ..p.query.clone() }), "{}", p.name);
    }
}

#[test]
fn solar_position_matches_known_values() {
    // Solar noon at the equator on an equinox-like declination: near the zenith.
    let (_, el) = solar_position(0.0, 81.0, 12.0);
    assert!(el > 88.0, "{el}");
    // Helsinki at solar noon on midsummer: 90 - 60.17 + 23.44 = 53.27 degrees, due south.
    let (az, el) = solar_position(60.17, 172.0, 12.0);
    assert!((el - 53.27).abs() < 0.05, "{el}");
    assert!((az - 180.0).abs() < 1e-6, "{az}");
    // Mornings are in the east, afternoons in the west, symmetric about noon.
    let (am, el_am) = solar_position(60.17, 172.0, 9.0);
    let (pm, el_pm) = solar_position(60.17, 172.0, 15.0);
    assert!(am < 180.0 && pm > 180.0);
    assert!((am + pm - 360.0).abs() < 1e-9 && (el_am - el_pm).abs() < 1e-9);
    // Direction vectors: east is +X, north -Z.
    let east = Light { sun: SunPosition::angles(90.0, 30.0), ..Light::default() };
    let d = east.direction_to_sun().unwrap();
    assert!((d[0] - 30f64.to_radians().cos()).abs() < 1e-12 && d[2].abs() < 1e-12);
    assert!((d[1] - 0.5).abs() < 1e-12);
}

#[test]
fn files_pair_or_single_and_bad_ones_are_named() {
    let p = Path::new("c.toml");
    let pair = ConditionsFile::parse(
        "description = \"dusk\"\n[query.light]\nmodel = \"sun\"\nsun = { latitude_deg = 45.0, day_of_year = 80, \
         solar_time_h = 17.0 }\n[query.camera]\nexposure_ev = -1.0\ncodec = { codec = \"jpeg\", quality = 70 }\n",
        true,
        p,
    )
    .unwrap();
    let ConditionsFile::Pair(preset) = &pair else { panic!("a pair") };
    assert_eq!(preset.query.camera.exposure_ev, -1.0);
    assert_eq!(preset.query.camera.codec, Codec::Jpeg { quality: 70 });
    assert!(preset.reference.renders_plain(), "a missing flight is identical's");
    assert_eq!(pair.for_flight(Flight::Query).name, "c.toml/query");

    let single =
        ConditionsFile::parse(r#"{"atmosphere": {"visibility_m": 3000}}"#, false, Path::new("h.json")).unwrap();
    assert_eq!(single.for_flight(Flight::Reference).atmosphere.visibility_m, Some(3000.0));
    assert_eq!(single.for_flight(Flight::Query).name, "h.json");

    let bad = |text: &str, toml: bool| ConditionsFile::parse(text, toml, p).unwrap_err().to_string();
    assert!(bad("[query.camera]\nexposure = 1.0\n", true).contains("unknown field `exposure`"));
    assert!(bad("[query.camera]\nexposure_time_s = -0.01\n", true).contains("query.camera.exposure_time_s"));
    assert!(bad("[query.camera]\nexposure_ev = nan\n", true).contains("query.camera.exposure_ev"));
    assert!(bad(r#"{"viewpoint": {"altitude_ratio": 7}}"#, false).contains("conditions.viewpoint.altitude_ratio"));
    let night = bad("[query.light]\nmodel = \"sun\"\nsun = { azimuth_deg = 10.0, elevation_deg = -5.0 }\n", true);
    assert!(night.contains("query.light.sun.elevation_deg"), "{night}");
    let both = bad("[query.light.sun]\nazimuth_deg = 1.0\nlatitude_deg = 3.0\n", true);
    assert!(both.contains("give either"), "{both}");
    assert!(bad("[query", true).starts_with("c.toml:"));
}

#[test]
fn resolve_takes_presets_and_files() {
    assert_eq!(resolve("revisit", Flight::Query).unwrap().name, "revisit/query");
    assert!(matches!(resolve("nope", Flight::Query), Err(ConditionsError::Unknown(_))));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.toml");
    std::fs::write(&path, "seed = 9\n").unwrap();
    assert_eq!(resolve(path.to_str().unwrap(), Flight::Query).unwrap().seed, 9);
    let missing = resolve(dir.path().join("missing.json").to_str().unwrap(), Flight::Query).unwrap_err();
    assert!(matches!(missing, ConditionsError::Io { .. }));
}

#[test]
fn conditions_round_trip_through_json() {
    for p in presets() {
        let text = serde_json::to_string(&p.query).unwrap();
        let back: Conditions = serde_json::from_str(&text).unwrap();
        assert_eq!(back, p.query, "{}", p.name);
    }
}
