//! The rig's yaw convention checked through the renderer: from the same drone pose, the
//! camera yawed 90 degrees sees the nadir camera's image turned by a quarter.

use glam::DVec3;
use ref_raster::{RasterConfig, RasterScene, render_views};
use ref_rig::{CameraModel, DronePose, Rig, RigCamera};

#[test]
fn yaw_90_camera_sees_the_yaw_0_image_turned_a_quarter() {
    let scene = ref_synth::generate(&ref_synth::CityConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let prepared = RasterScene::new(&scene).unwrap_or_else(|e| panic!("{e}"));
    let cam = |yaw_deg: f64| RigCamera { name: String::new(), yaw_deg, pitch_deg: 0.0, roll_deg: 0.0 };
    // Square images with a centred principal point: a quarter turn maps pixel centres onto
    // pixel centres. One sample per pixel, so the sample positions turn with the image.
    let rig = Rig {
        model: CameraModel { width: 128, height: 128, fov_x_deg: 60.0, ..CameraModel::default() },
        cameras: vec![cam(0.0), cam(90.0)],
    };
    rig.validate().unwrap_or_else(|e| panic!("{e}"));
    let pose = DronePose {
        index: 0,
        distance_m: 0.0,
        position: DVec3::new(37.0, 120.0, -21.0),
        heading_rad: 0.4,
        pitch_rad: 0.0,
        roll_rad: 0.0,
    };
    let config = RasterConfig { samples: 1, ..RasterConfig::default() };
    let frames =
        render_views(&prepared, &rig.cameras(pose.world_from_body()), &config).unwrap_or_else(|e| panic!("{e}"));
    let (old, new) = (&frames[0], &frames[1]);
    let n = 128usize;
    // Yawing the camera counter-clockwise (seen from above) turns the image content clockwise:
    // new(x, y) = old(y, n - 1 - x). The opposite turn must not match.
    let (mut same, mut opposite) = (0usize, 0usize);
    for y in 0..n {
        for x in 0..n {
            let a = &new.rgb[(y * n + x) * 3..(y * n + x) * 3 + 3];
            let b = &old.rgb[((n - 1 - x) * n + y) * 3..((n - 1 - x) * n + y) * 3 + 3];
            let c = &old.rgb[(x * n + (n - 1 - y)) * 3..(x * n + (n - 1 - y)) * 3 + 3];
            let close = |p: &[u8], q: &[u8]| p.iter().zip(q).all(|(u, v)| u.abs_diff(*v) <= 2);
            same += usize::from(close(a, b));
            opposite += usize::from(close(a, c));
        }
    }
    // Coverage turns exactly (the sub-pixel grid turns onto itself), but texture filtering
    // does not quite: quad derivatives are coarse (taken along a quad's top row and left
    // column, which the turn swaps), so the level of detail, and a colour by a level or two,
    // can differ. Within 2 levels per channel at 99% of pixels; the wrong turn matches far
    // fewer.
    assert!(same * 100 >= 99 * n * n, "only {same} of {} pixels match the quarter turn", n * n);
    assert!(opposite * 2 < n * n, "the opposite turn matches {opposite} pixels too");
}

#[test]
fn the_trajectory_example_in_the_readme_parses_and_samples() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../trajectories/README.md");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let json = text.split("```json").nth(1).and_then(|s| s.split("```").next()).unwrap_or_default();
    let t: ref_rig::Trajectory = serde_json::from_str(json).unwrap_or_else(|e| panic!("README example: {e}\n{json}"));
    t.validate().unwrap_or_else(|e| panic!("{e}"));
    let poses = t.sample(&|_, _| 0.0);
    assert_eq!(poses.len(), 200);
    assert!((t.length_m() - 600.0).abs() < 1e-9);
}

#[test]
fn rig_and_trajectory_files_load_and_bad_ones_name_the_file() {
    let dir = std::env::temp_dir().join(format!("ref-rig-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let good = dir.join("rig.json");
    let text = serde_json::to_string_pretty(&Rig::reference()).unwrap_or_default();
    std::fs::write(&good, &text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(Rig::load(&good).unwrap_or_else(|e| panic!("{e}")), Rig::reference());
    let cases = [
        ("unknown.json", text.replacen("\"yaw_deg\"", "\"yaw\"", 1), "yaw"),
        ("pitch.json", text.replacen("\"pitch_deg\": 0.0", "\"pitch_deg\": 120.0", 1), "pitch_deg"),
        ("broken.json", text[..text.len() / 2].to_owned(), "EOF"),
    ];
    for (name, body, needle) in cases {
        let p = dir.join(name);
        std::fs::write(&p, body).unwrap_or_else(|e| panic!("{e}"));
        let e = Rig::load(&p).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains(name) && e.contains(needle), "{name}: {e}");
    }
    let missing = dir.join("missing.json");
    let e = ref_rig::Trajectory::load(&missing).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("missing.json"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_rig_example_in_the_readme_parses_as_toml() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../trajectories/README.md");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let toml_text = text.split("```toml").nth(1).and_then(|s| s.split("```").next()).unwrap_or_default();
    let dir = std::env::temp_dir().join(format!("ref-rig-readme-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let file = dir.join("rig.toml");
    std::fs::write(&file, toml_text).unwrap_or_else(|e| panic!("{e}"));
    let rig = Rig::load(&file).unwrap_or_else(|e| panic!("README rig example: {e}\n{toml_text}"));
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(rig.cameras.len(), 2);
    assert_eq!(rig.camera_name(0), "cam0_yaw0");
    assert_eq!(rig.camera_name(1), "diag");
    assert!((rig.model.focal_px() - 400.0).abs() < 1e-3);
}
