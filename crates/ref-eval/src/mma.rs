//! Rotated-pair mean matching accuracy (the paper's HPatches study): for image pairs with
//! known ground truth, the second image is rotated in steps over 0-360 degrees; each step is
//! matched (mutual nearest neighbours) and MMA at 1-10 px is the mean over pairs of the
//! fraction of matches whose reference keypoint lies within the threshold of where the ground
//! truth maps the query keypoint; "with RANSAC" counts only the RANSAC inliers.
//!
//! Ground truth is a homography (HPatches: `<seq>/1.ppm .. 6.ppm` and `H_1_k`), or, for pairs
//! rendered by `ref-dataset render`, the query's depth lifted to 3D and projected into the
//! reference camera (points that are sky or leave the reference view have no ground truth and
//! are left out of that pair's fraction).

use std::path::Path;

use ref_features::{FeatureExtractor, Features, RgbImage};
use ref_match::{MatchConfig, RansacConfig, correspondences, match_features, verify};

use crate::EvalError;

/// Maps a query point (pixel-index coordinates) to the reference image, or `None`.
pub type GroundTruth = Box<dyn Fn([f64; 2]) -> Option<[f64; 2]> + Send + Sync>;

/// A pair with ground truth.
pub struct Pair {
    pub name: String,
    pub query: RgbImage,
    pub reference: RgbImage,
    pub truth: GroundTruth,
}

impl std::fmt::Debug for Pair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Pair({})", self.name)
    }
}

/// Settings of the study.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MmaConfig {
    pub angles_deg: Vec<f64>,
    pub thresholds_px: Vec<f64>,
    pub matching: MatchConfig,
    pub ransac: RansacConfig,
}

impl Default for MmaConfig {
    fn default() -> Self {
        MmaConfig {
            angles_deg: (0..24).map(|k| 15.0 * k as f64).collect(),
            thresholds_px: (1..=10).map(f64::from).collect(),
            matching: MatchConfig::default(),
            ransac: RansacConfig::default(),
        }
    }
}

/// Applies a row-major homography to a point.
pub fn apply_h(h: &[f64; 9], p: [f64; 2]) -> Option<[f64; 2]> {
    let w = h[6] * p[0] + h[7] * p[1] + h[8];
    (w.abs() > 1e-12).then(|| [(h[0] * p[0] + h[1] * p[1] + h[2]) / w, (h[3] * p[0] + h[4] * p[1] + h[5]) / w])
}

/// Rotates an image by `deg` counter-clockwise as displayed about its centre, on a canvas large
/// enough to hold it (black outside), bilinear. Returns the image and the map from input to
/// output pixel-index coordinates.
pub fn rotate(img: &RgbImage, deg: f64) -> (RgbImage, [f64; 9]) {
    let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
    let (w, h) = (img.width as f64, img.height as f64);
    let (nw, nh) = ((w * c.abs() + h * s.abs()).round().max(1.0), (w * s.abs() + h * c.abs()).round().max(1.0));
    // Continuous coordinates (pixel centres at +0.5), y down: a counter-clockwise turn on screen
    // is x' = c x + s y, y' = -s x + c y about the centres.
    let (cx, cy, ncx, ncy) = (w / 2.0, h / 2.0, nw / 2.0, nh / 2.0);
    let fwd = [
        c,
        s,
        ncx - c * cx - s * cy + 0.5 * (c + s) - 0.5,
        -s,
        c,
        ncy + s * cx - c * cy + 0.5 * (c - s) - 0.5,
        0.0,
        0.0,
        1.0,
    ];
    let (ow, oh) = (nw as u32, nh as u32);
    let mut data = vec![0u8; (ow * oh * 3) as usize];
    for y in 0..oh {
        for x in 0..ow {
            // Inverse map of the output pixel centre to input continuous coordinates.
            let (dx, dy) = (x as f64 + 0.5 - ncx, y as f64 + 0.5 - ncy);
            let (sx, sy) = (c * dx - s * dy + cx - 0.5, s * dx + c * dy + cy - 0.5);
            if sx < -0.5 || sy < -0.5 || sx > w - 0.5 || sy > h - 0.5 {
                continue;
            }
            let (x0, y0) = (sx.floor().clamp(0.0, w - 1.0), sy.floor().clamp(0.0, h - 1.0));
            let (x1, y1) = ((x0 + 1.0).min(w - 1.0), (y0 + 1.0).min(h - 1.0));
            let (fx, fy) = ((sx - x0).clamp(0.0, 1.0), (sy - y0).clamp(0.0, 1.0));
            for ch in 0..3 {
                let p = |xx: f64, yy: f64| img.pixel(xx as u32, yy as u32)[ch] as f64;
                let v = (1.0 - fy) * ((1.0 - fx) * p(x0, y0) + fx * p(x1, y0))
                    + fy * ((1.0 - fx) * p(x0, y1) + fx * p(x1, y1));
                data[((y * ow + x) * 3) as usize + ch] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    (RgbImage { width: ow, height: oh, data }, fwd)
}

/// MMA of one rotation step, per threshold.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MmaRow {
    pub angle_deg: f64,
    /// Mean over pairs of the fraction of correct matches, per threshold (same order as the
    /// config's thresholds).
    pub mma: Vec<f64>,
    /// The same over RANSAC inliers only.
    pub mma_ransac: Vec<f64>,
    /// Mean matches and inliers per pair.
    pub matches: f64,
    pub inliers: f64,
}

/// The study's results.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MmaResult {
    pub method: String,
    pub fingerprint: String,
    pub pairs: Vec<String>,
    pub config: MmaConfig,
    pub rows: Vec<MmaRow>,
}

fn fraction(matches: &[([f64; 2], [f64; 2])], truth: &GroundTruth, to_rot: &[f64; 9], t: f64) -> Option<f64> {
    let mut n = 0usize;
    let mut good = 0usize;
    for (a, b) in matches {
        let Some(p) = truth(*a).and_then(|p| apply_h(to_rot, p)) else { continue };
        n += 1;
        if ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2)).sqrt() <= t {
            good += 1;
        }
    }
    (n > 0).then(|| good as f64 / n as f64)
}

/// Runs the study for one extractor over `pairs`.
pub fn rotated_mma(
    extractor: &dyn FeatureExtractor,
    pairs: &[Pair],
    cfg: &MmaConfig,
    progress: &dyn crate::Progress,
) -> Result<MmaResult, EvalError> {
    if pairs.is_empty() {
        return Err(EvalError::Config("no image pairs for the MMA study".into()));
    }
    progress.start(&format!("mma {}", extractor.method()), (pairs.len() * cfg.angles_deg.len()) as u64);
    let queries: Vec<Features> = pairs.iter().map(|p| extractor.extract(&p.query)).collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for &angle in &cfg.angles_deg {
        let nt = cfg.thresholds_px.len();
        let (mut sum, mut sum_r, mut counted, mut counted_r) =
            (vec![0.0; nt], vec![0.0; nt], vec![0usize; nt], vec![0usize; nt]);
        let (mut matches, mut inliers) = (0usize, 0usize);
        for (pair, qf) in pairs.iter().zip(&queries) {
            let (rot, to_rot) = rotate(&pair.reference, angle);
            let rf = extractor.extract(&rot)?;
            let m = match_features(qf, &rf, &cfg.matching)?;
            let corr = correspondences(&m, qf, &rf)?;
            let all: Vec<([f64; 2], [f64; 2])> = corr.iter().map(|c| (c.a, c.b)).collect();
            let v = verify(&corr, &cfg.ransac)?;
            let kept: Vec<([f64; 2], [f64; 2])> =
                v.as_ref().map(|v| v.inliers.iter().map(|&i| all[i as usize]).collect()).unwrap_or_default();
            matches += all.len();
            inliers += kept.len();
            for (k, &t) in cfg.thresholds_px.iter().enumerate() {
                // A pair without any verifiable match counts as 0 (it found nothing correct).
                sum[k] += fraction(&all, &pair.truth, &to_rot, t).unwrap_or(0.0);
                counted[k] += 1;
                sum_r[k] += fraction(&kept, &pair.truth, &to_rot, t).unwrap_or(0.0);
                counted_r[k] += 1;
            }
            progress.inc(1);
        }
        let n = pairs.len() as f64;
        rows.push(MmaRow {
            angle_deg: angle,
            mma: sum.iter().zip(&counted).map(|(s, c)| s / (*c).max(1) as f64).collect(),
            mma_ransac: sum_r.iter().zip(&counted_r).map(|(s, c)| s / (*c).max(1) as f64).collect(),
            matches: matches as f64 / n,
            inliers: inliers as f64 / n,
        });
    }
    progress.finish();
    Ok(MmaResult {
        method: extractor.method().into(),
        fingerprint: extractor.fingerprint(),
        pairs: pairs.iter().map(|p| p.name.clone()).collect(),
        config: cfg.clone(),
        rows,
    })
}

/// Reads an HPatches sequence folder: pairs (1, k) for k = 2..6 with `H_1_k`.
pub fn hpatches_pairs(dir: &Path) -> Result<Vec<Pair>, EvalError> {
    let read = |name: &str| -> Result<RgbImage, EvalError> { crate::cache::read_image(&dir.join(name)) };
    let first = ["1.ppm", "1.png", "1.jpg"]
        .iter()
        .find(|n| dir.join(n).is_file())
        .ok_or_else(|| EvalError::io(dir, "no 1.ppm (not an HPatches sequence folder)"))?;
    let ext = first.rsplit('.').next().unwrap_or("ppm");
    let a = read(first)?;
    let mut out = Vec::new();
    for k in 2..=6 {
        let hp = dir.join(format!("H_1_{k}"));
        if !hp.is_file() {
            continue;
        }
        let text = ref_files::read_text(&hp, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| EvalError::io(&hp, e))?;
        let v: Vec<f64> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| EvalError::io(&hp, format!("not a 3x3 matrix: {e}")))?;
        let h: [f64; 9] = v.try_into().map_err(|_| EvalError::io(&hp, "not 9 numbers"))?;
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        // HPatches homographies map continuous pixel coordinates; ours are pixel-index based.
        let truth: GroundTruth =
            Box::new(move |p| apply_h(&h, [p[0] + 0.5, p[1] + 0.5]).map(|q| [q[0] - 0.5, q[1] - 0.5]));
        out.push(Pair {
            name: format!("{name}/1-{k}"),
            query: a.clone(),
            reference: read(&format!("{k}.{ext}"))?,
            truth,
        });
    }
    if out.is_empty() {
        return Err(EvalError::io(dir, "no H_1_k files"));
    }
    Ok(out)
}

/// Pairs from a rendered dataset: each query (at most `max_pairs`) with its true reference in
/// the reference camera yawed `yaw_deg`; ground truth from the query's depth and both poses.
pub fn rendered_pairs(root: &Path, max_pairs: usize, yaw_deg: f64) -> Result<Vec<Pair>, EvalError> {
    let cfg =
        crate::EvalConfig { angles_deg: vec![yaw_deg], max_queries: Some(max_pairs), ..crate::EvalConfig::default() };
    let ds = ref_dataset_format::Dataset::open(root)?;
    let bench = crate::protocol::Benchmark::from_dataset(&ds, &cfg)?;
    let (qt, rt) = (
        ds.trajectory(&bench.query_trajectory).ok_or_else(|| EvalError::io(root, "query trajectory vanished"))?,
        ds.trajectory(&bench.reference_trajectory)
            .ok_or_else(|| EvalError::io(root, "reference trajectory vanished"))?,
    );
    let unit = qt.record.depth_unit_m.unwrap_or(1.0);
    let mut out = Vec::new();
    for q in &bench.queries {
        let qv = qt
            .views
            .iter()
            .find(|v| v.image == q.image.path)
            .ok_or_else(|| EvalError::io(root, "query view missing"))?;
        let Some(rv) =
            rt.views.iter().find(|v| v.camera == bench.angles[0].camera && v.image_index == q.truth.true_reference)
        else {
            continue;
        };
        let depth_rel = qv.depth.clone().ok_or_else(|| {
            EvalError::io(&root.join(&qv.image), "the dataset has no depth (render with --depth png16 or npy)")
        })?;
        let (dw, dh, depth) =
            ref_dataset_format::depth::read_depth(&root.join(&depth_rel), qt.record.depth_format, unit)
                .map_err(|e| EvalError::io(&root.join(&depth_rel), e))?;
        let (qc, rc) = (qt.camera(qv), rt.camera(rv));
        let truth: GroundTruth = Box::new(move |p| {
            let (x, y) = (p[0].round(), p[1].round());
            if x < 0.0 || y < 0.0 || x >= dw as f64 || y >= dh as f64 {
                return None;
            }
            let z = depth[(y as u32 * dw + x as u32) as usize] as f64;
            if !(z > 0.0 && z.is_finite()) {
                return None;
            }
            let (u, v) = (p[0] + 0.5, p[1] + 0.5);
            let p_cam = glam::DVec3::new((u - qc.cx_px) / qc.fx_px * z, (v - qc.cy_px) / qc.fy_px * z, z);
            let p_world = qc.world_from_camera.transform_point3(p_cam);
            let (pu, pv, _) = rc.project(p_world.as_vec3())?;
            (pu >= 0.0 && pv >= 0.0 && pu < rc.width as f64 && pv < rc.height as f64).then_some([pu - 0.5, pv - 0.5])
        });
        out.push(Pair {
            name: format!("{}/{} - {}/{}", bench.query_trajectory, q.image.image_index, rv.camera, rv.image_index),
            query: crate::cache::read_image(&root.join(&q.image.path))?,
            reference: crate::cache::read_image(&root.join(&rv.image))?,
            truth,
        });
    }
    Ok(out)
}

/// `mma.csv`: `angle_deg,matches,inliers,mma_<t>px,mma_ransac_<t>px...`, one row per angle.
pub fn csv(r: &MmaResult) -> String {
    let mut csv = String::from("angle_deg,matches,inliers");
    for t in &r.config.thresholds_px {
        csv.push_str(&format!(",mma_{t}px,mma_ransac_{t}px"));
    }
    csv.push('\n');
    for row in &r.rows {
        csv.push_str(&format!("{},{:.1},{:.1}", row.angle_deg, row.matches, row.inliers));
        for (m, mr) in row.mma.iter().zip(&row.mma_ransac) {
            csv.push_str(&format!(",{m:.4},{mr:.4}"));
        }
        csv.push('\n');
    }
    csv
}

/// The MMA curves: MMA against the rotation angle, one colour per pixel threshold (1, 3, 5 and
/// 10 px where the study has them, else its first four), solid over all matches and dashed over
/// RANSAC inliers (`mma.csv` has every threshold).
pub fn figure(r: &MmaResult) -> Result<ref_figures::Figure, EvalError> {
    use ref_figures::chart::{LineChart, PALETTE, Series};
    let angles: Vec<f64> = r.rows.iter().map(|row| row.angle_deg).collect();
    let (Some(lo), Some(hi)) = (angles.iter().copied().reduce(f64::min), angles.iter().copied().reduce(f64::max))
    else {
        return Err(EvalError::Config("no MMA rows to plot".into()));
    };
    let pad = ((hi - lo) * 0.03).max(2.0);
    let ts = &r.config.thresholds_px;
    let mut shown: Vec<usize> = (0..ts.len()).filter(|&k| [1.0, 3.0, 5.0, 10.0].contains(&ts[k])).collect();
    if shown.is_empty() {
        shown = (0..ts.len().min(4)).collect();
    }
    let mut series = Vec::new();
    for (c, &k) in shown.iter().enumerate() {
        let (t, rgb) = (ts[k], PALETTE[c % PALETTE.len()]);
        for (ransac, what) in [(false, "matches"), (true, "RANSAC inliers")] {
            let pts = r
                .rows
                .iter()
                .filter_map(|row| {
                    let v = if ransac { row.mma_ransac.get(k) } else { row.mma.get(k) };
                    v.map(|v| (row.angle_deg, v * 100.0))
                })
                .collect();
            let mut s = Series::line(rgb, pts);
            s.dashed = ransac;
            s.markers = !ransac;
            s.label = format!("{t} px, {what}");
            series.push(s);
        }
    }
    let chart = LineChart {
        title: format!("Mean matching accuracy of {} under rotation", r.method),
        subtitle: format!("{} image pairs, each rotated by every angle", r.pairs.len()),
        x_label: "rotation of the second image (degrees)".into(),
        y_label: "MMA (%)".into(),
        x: (lo - pad, hi + pad),
        y: (0.0, 100.0),
        x_ticks: if angles.len() <= 16 { angles } else { Vec::new() },
        y_ticks: vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0],
        width: 1000,
        height: 600,
        series,
    };
    chart.figure().map_err(|e| EvalError::Config(e.to_string()))
}

/// Writes `mma.json`, `mma.csv` and the figure `mma.{svg,png,pdf}` into `dir`.
pub fn write_results(dir: &Path, r: &MmaResult) -> Result<(), EvalError> {
    let json = serde_json::to_string_pretty(r).map_err(|e| EvalError::io(dir, e))?;
    crate::report::write_atomic(&dir.join("mma.json"), json.as_bytes())?;
    crate::report::write_atomic(&dir.join("mma.csv"), csv(r).as_bytes())?;
    if !r.rows.is_empty() {
        crate::plot::write_figure(&dir.join("mma"), &figure(r)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_map_agrees_with_the_pixels() {
        // A 40x20 image with one bright pixel; after rotating, the map sends it to the bright pixel.
        let mut data = vec![0u8; 40 * 20 * 3];
        let (px, py) = (30usize, 5usize);
        data[(py * 40 + px) * 3..(py * 40 + px) * 3 + 3].copy_from_slice(&[255, 255, 255]);
        let img = RgbImage { width: 40, height: 20, data };
        for deg in [0.0, 90.0, 180.0, 270.0] {
            let (r, h) = rotate(&img, deg);
            let q = apply_h(&h, [px as f64, py as f64]).unwrap_or([-1.0, -1.0]);
            let (x, y) = (q[0].round() as u32, q[1].round() as u32);
            assert!((q[0] - x as f64).abs() < 1e-9 && (q[1] - y as f64).abs() < 1e-9, "{deg}: {q:?}");
            assert_eq!(r.pixel(x, y), [255, 255, 255], "{deg}");
        }
        let (r90, _) = rotate(&img, 90.0);
        assert_eq!((r90.width, r90.height), (20, 40));
        // 90 degrees counter-clockwise equals numpy's rot90.
        assert_eq!(r90, img.rot90_ccw());
    }
}
