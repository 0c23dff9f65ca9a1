//! `poses.csv`: one row per image of a trajectory, by pose then camera.
//!
//! The header names every column with its frame and unit: `world_from_camera_*` is the
//! camera-to-world transform of the OpenCV camera frame (x right, y down, z forward) in the
//! scene's world frame (+Y up), row-major 3x4 with the translation in metres; `drone_*_m` is
//! the drone body's position in metres; `heading_deg` its yaw (body +X from world +X,
//! counter-clockwise seen from above); `distance_m` the distance flown along the trajectory.
//! Files of dataset layout 1 (columns `r00 ... tz`, `drone_x`, ...) are read as well.

use glam::{DAffine3, DMat3, DVec3};

/// The columns, in order.
pub const COLUMNS: [&str; 22] = [
    "image_index",
    "pose_index",
    "camera",
    "image",
    "depth",
    "world_from_camera_r00",
    "world_from_camera_r01",
    "world_from_camera_r02",
    "world_from_camera_tx_m",
    "world_from_camera_r10",
    "world_from_camera_r11",
    "world_from_camera_r12",
    "world_from_camera_ty_m",
    "world_from_camera_r20",
    "world_from_camera_r21",
    "world_from_camera_r22",
    "world_from_camera_tz_m",
    "drone_x_m",
    "drone_y_m",
    "drone_z_m",
    "heading_deg",
    "distance_m",
];

/// The same columns as dataset layout 1 named them.
const COLUMNS_V1: [&str; 22] = [
    "image_index",
    "pose_index",
    "camera",
    "image",
    "depth",
    "r00",
    "r01",
    "r02",
    "tx",
    "r10",
    "r11",
    "r12",
    "ty",
    "r20",
    "r21",
    "r22",
    "tz",
    "drone_x",
    "drone_y",
    "drone_z",
    "heading_deg",
    "distance_m",
];

/// One image of a trajectory: one row of `poses.csv`.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// The image's index (the file name).
    pub image_index: u32,
    /// Pose index along the trajectory.
    pub pose_index: u32,
    /// Camera (folder) name.
    pub camera: String,
    /// Index of the camera in the rig (not a column: the camera's position in the rig).
    pub camera_index: usize,
    /// Colour image, relative to the dataset root.
    pub image: String,
    /// Depth image, relative to the dataset root (if depth is stored).
    pub depth: Option<String>,
    /// Camera pose, OpenCV camera frame.
    pub world_from_camera: DAffine3,
    /// Drone position, world metres.
    pub drone_position: DVec3,
    /// Drone heading, degrees (yaw of body +X from world +X, counter-clockwise from above).
    pub heading_deg: f64,
    /// Distance flown along the trajectory, metres.
    pub distance_m: f64,
}

impl View {
    /// The drone body pose (body +X forward, +Y up, +Z right).
    pub fn world_from_body(&self) -> DAffine3 {
        DAffine3::from_mat3_translation(DMat3::from_rotation_y(self.heading_deg.to_radians()), self.drone_position)
    }
}

/// Row-major 3x4 of an affine transform.
pub fn rows3x4(m: DAffine3) -> [[f64; 4]; 3] {
    let (r, t) = (m.matrix3, m.translation);
    [
        [r.x_axis.x, r.y_axis.x, r.z_axis.x, t.x],
        [r.x_axis.y, r.y_axis.y, r.z_axis.y, t.y],
        [r.x_axis.z, r.y_axis.z, r.z_axis.z, t.z],
    ]
}

/// The file's text for these views.
pub fn write(views: &[View]) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for v in views {
        s.push_str(&format!(
            "{},{},{},{},{}",
            v.image_index,
            v.pose_index,
            v.camera,
            v.image,
            v.depth.as_deref().unwrap_or_default()
        ));
        for row in rows3x4(v.world_from_camera) {
            for x in row {
                s.push_str(&format!(",{x:.9}"));
            }
        }
        s.push_str(&format!(
            ",{:.6},{:.6},{:.6},{:.6},{:.6}\n",
            v.drone_position.x, v.drone_position.y, v.drone_position.z, v.heading_deg, v.distance_m
        ));
    }
    s
}

/// Parses the file's text; `cameras` are the rig's camera names in rig order. The error says
/// which line and field is wrong.
pub fn parse(text: &str, cameras: &[String]) -> Result<Vec<View>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty file")?.split(',').collect();
    let idx = COLUMNS
        .iter()
        .zip(COLUMNS_V1)
        .map(|(name, old)| {
            header
                .iter()
                .position(|h| h == name)
                .or_else(|| header.iter().position(|h| *h == old))
                .ok_or(format!("no column '{name}'"))
        })
        .collect::<Result<Vec<usize>, String>>()?;
    let mut views = Vec::new();
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let get = |i: usize| f.get(idx[i]).copied().ok_or(format!("line {}: too few fields", n + 2));
        let num = |i: usize| -> Result<f64, String> {
            get(i)?.parse::<f64>().map_err(|e| format!("line {}: field {}: {e}", n + 2, header[idx[i]]))
        };
        let m: Vec<f64> = (5..17).map(num).collect::<Result<_, _>>()?;
        let world_from_camera = DAffine3::from_cols(
            DVec3::new(m[0], m[4], m[8]),
            DVec3::new(m[1], m[5], m[9]),
            DVec3::new(m[2], m[6], m[10]),
            DVec3::new(m[3], m[7], m[11]),
        );
        let camera = get(2)?.to_owned();
        let camera_index = cameras
            .iter()
            .position(|c| *c == camera)
            .ok_or(format!("line {}: camera '{camera}' is not in the rig", n + 2))?;
        let depth = get(4)?;
        views.push(View {
            image_index: num(0)? as u32,
            pose_index: num(1)? as u32,
            camera,
            camera_index,
            image: get(3)?.to_owned(),
            depth: (!depth.is_empty()).then(|| depth.to_owned()),
            world_from_camera,
            drone_position: DVec3::new(num(17)?, num(18)?, num(19)?),
            heading_deg: num(20)?,
            distance_m: num(21)?,
        });
    }
    Ok(views)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_layout_1_is_read() {
        let view = View {
            image_index: 7,
            pose_index: 3,
            camera: "cam1_yaw15".into(),
            camera_index: 1,
            image: "brown/cam1_yaw15/00007.png".into(),
            depth: Some("brown/depth/cam1_yaw15/00007.depth.png".into()),
            world_from_camera: DAffine3::from_rotation_z(0.5) * DAffine3::from_translation(DVec3::new(1.0, 2.0, 3.0)),
            drone_position: DVec3::new(1.5, 100.25, -3.0),
            heading_deg: 90.0,
            distance_m: 12.0,
        };
        let cameras = vec!["cam0_yaw0".to_owned(), "cam1_yaw15".to_owned()];
        let text = write(std::slice::from_ref(&view));
        assert!(text.starts_with("image_index,pose_index,camera,image,depth,world_from_camera_r00,"), "{text}");
        let back = parse(&text, &cameras).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.len(), 1);
        assert!(back[0].world_from_camera.abs_diff_eq(view.world_from_camera, 1e-9));
        assert_eq!((back[0].camera_index, back[0].distance_m), (1, 12.0));
        // The same file with layout 1's column names.
        let old = text.replacen(&COLUMNS.join(","), &COLUMNS_V1.join(","), 1);
        assert_eq!(parse(&old, &cameras).map(|v| v.len()), Ok(1));
        // A camera outside the rig and a bad number are named.
        assert!(parse(&text, &cameras[..1]).is_err_and(|e| e.contains("cam1_yaw15")));
        let bad = text.replace("100.250000", "x");
        assert!(parse(&bad, &cameras).is_err_and(|e| e.contains("line 2") && e.contains("drone_y_m")));
    }
}
