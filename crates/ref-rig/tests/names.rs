//! Trajectory and camera names become folders of a dataset: only one plain folder name each,
//! so nothing a trajectory or rig file says can write outside the dataset (or over its depth
//! folder).

use ref_rig::{Altitude, HeadingRule, Rig, RigCamera, Spacing, Trajectory};

fn trajectory(name: &str) -> Trajectory {
    Trajectory {
        name: name.into(),
        waypoints_m: vec![[0.0, 0.0], [100.0, 0.0]],
        altitude: Altitude::AboveGround { altitude_m: 120.0 },
        spacing: Spacing::Count { count: 5 },
        heading: HeadingRule::AlongPath { offset_deg: 0.0 },
        index_from: None,
    }
}

#[test]
fn only_plain_folder_names_are_accepted() {
    for good in ["brown", "yellow", "q-1.v2", "A_b"] {
        assert!(trajectory(good).validate().is_ok(), "{good} refused");
    }
    for bad in ["", ".", "..", "../x", "a/b", "a\\b", ".hidden", "results", "a b", "x\0y", &"n".repeat(129)] {
        let e = trajectory(bad).validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("name") && e.contains("folder"), "{bad:?} accepted or unclear: {e}");
    }
    let mut rig = Rig::query();
    assert!(rig.validate().is_ok());
    for bad in ["../../x", "depth", "..", "cam/0", ".tmp"] {
        rig.cameras = vec![RigCamera { name: bad.into(), yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 }];
        let e = rig.validate().err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("camera 0") && e.contains("folder"), "{bad:?} accepted or unclear: {e}");
    }
}

#[test]
fn a_rig_has_at_most_max_cameras() {
    let camera = |k: usize| ref_rig::RigCamera { name: format!("c{k}"), yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0 };
    let mut rig = ref_rig::Rig::reference();
    rig.cameras = (0..ref_rig::MAX_CAMERAS).map(camera).collect();
    assert!(rig.validate().is_ok());
    rig.cameras.push(camera(ref_rig::MAX_CAMERAS));
    let e = rig.validate().err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("65 cameras, more than 64"), "{e}");
}
