//! Shared pieces of the SIFT integration tests: the third-party data folder, the OpenCV peer
//! (`tests/helpers/opencv_sift.py`), image crops and rotations, keypoint correspondence and
//! mutual-nearest-neighbour matching.
#![allow(dead_code)]

use ref_features::RgbImage;
use ref_sift::{GrayImage, Sift, SiftConfig, SiftFeatures, SiftKeypoint};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use ref_testkit::shared;

/// A Python with cv2 and numpy (`REF_PYTHON`, else `python3`), or `None` after printing
/// "skipped: no Python with cv2 (set REF_PYTHON)"; a failure instead with `REF_REQUIRE_PEERS=1`.
pub fn python_with_cv2() -> Option<PathBuf> {
    let python = std::env::var_os("REF_PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into());
    let ok = std::process::Command::new(&python)
        .args(["-c", "import cv2, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(python);
    }
    if std::env::var("REF_REQUIRE_PEERS").as_deref() == Ok("1") {
        panic!("no Python with cv2 at {} but REF_REQUIRE_PEERS=1", python.display());
    }
    eprintln!("skipped: no Python with cv2 (set REF_PYTHON; tried {})", python.display());
    None
}

/// Decodes a PNG into RGB (alpha dropped, as cv2.imread(IMREAD_COLOR) drops it).
pub fn load_png(path: &Path) -> RgbImage {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (w, h, data) =
        ref_dataset_format::image::decode_rgb8(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    RgbImage::new(w, h, data).unwrap_or_else(|| panic!("{}: bad size", path.display()))
}

/// The `w x h` window of `img` with top-left pixel (`x0`, `y0`).
pub fn crop(img: &RgbImage, x0: u32, y0: u32, w: u32, h: u32) -> RgbImage {
    assert!(x0 + w <= img.width && y0 + h <= img.height, "crop outside the image");
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in y0..y0 + h {
        let start = ((y * img.width + x0) * 3) as usize;
        data.extend_from_slice(&img.data[start..start + (w * 3) as usize]);
    }
    RgbImage::new(w, h, data).unwrap_or_else(|| unreachable!())
}

/// A rigid map of pixel-index coordinates: `p_out = R(angle) (p_in - from) + to`, with
/// `R(a) = [[cos a, -sin a], [sin a, cos a]]` in image axes (x right, y down), so a positive
/// angle turns clockwise as displayed and adds `angle` to every image-axis direction angle.
#[derive(Debug, Clone, Copy)]
pub struct Rigid {
    pub angle_rad: f64,
    pub from: (f64, f64),
    pub to: (f64, f64),
}

impl Rigid {
    pub fn apply(&self, p: (f64, f64)) -> (f64, f64) {
        let (c, s) = (self.angle_rad.cos(), self.angle_rad.sin());
        let (dx, dy) = (p.0 - self.from.0, p.1 - self.from.1);
        (c * dx - s * dy + self.to.0, s * dx + c * dy + self.to.1)
    }

    pub fn inverse(&self) -> Rigid {
        Rigid { angle_rad: -self.angle_rad, from: self.to, to: self.from }
    }
}

/// The `w x h` image whose pixel `p` is `src` at `map.inverse()(p)`, bilinear, rounded to 8 bits.
pub fn resample(src: &RgbImage, map: &Rigid, w: u32, h: u32) -> RgbImage {
    let inv = map.inverse();
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = inv.apply((x as f64, y as f64));
            assert!(sx >= 0.0 && sy >= 0.0 && sx <= (src.width - 1) as f64 && sy <= (src.height - 1) as f64, "outside");
            let (x0, y0) = (sx.floor() as u32, sy.floor() as u32);
            let (x1, y1) = ((x0 + 1).min(src.width - 1), (y0 + 1).min(src.height - 1));
            let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
            let (a, b, c, d) = (src.pixel(x0, y0), src.pixel(x1, y0), src.pixel(x0, y1), src.pixel(x1, y1));
            for ch in 0..3 {
                let top = a[ch] as f64 * (1.0 - fx) + b[ch] as f64 * fx;
                let bottom = c[ch] as f64 * (1.0 - fx) + d[ch] as f64 * fx;
                data.push((top * (1.0 - fy) + bottom * fy).round() as u8);
            }
        }
    }
    RgbImage::new(w, h, data).unwrap_or_else(|| unreachable!())
}

/// Our SIFT (default settings) on an RGB image.
pub fn ours(img: &RgbImage) -> SiftFeatures {
    let sift = Sift::new(SiftConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    sift.detect_and_compute(&GrayImage::from_rgb(img)).unwrap_or_else(|e| panic!("{e}"))
}

/// OpenCV's output for one image, descriptors L2-normalised.
#[derive(Debug)]
pub struct OpenCv {
    pub version: String,
    pub gray_sha256: String,
    pub features: SiftFeatures,
}

/// Where the image comes from for the OpenCV peer.
pub enum Source<'a> {
    /// A PNG file read by cv2.imread.
    Png(&'a Path),
    /// Pixels we hold; written as raw RGB for the peer.
    Pixels(&'a RgbImage),
}

/// Runs `tests/helpers/opencv_sift.py` on the image.
pub fn opencv(python: &Path, source: Source, dir: &Path, name: &str) -> OpenCv {
    let script = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/helpers/opencv_sift.py"));
    let prefix = dir.join(name);
    let mut cmd = std::process::Command::new(python);
    cmd.arg(script).arg("--out").arg(&prefix);
    match source {
        Source::Png(p) => {
            cmd.arg("--image").arg(p);
        }
        Source::Pixels(img) => {
            let raw = dir.join(format!("{name}.rgb"));
            std::fs::write(&raw, &img.data).unwrap_or_else(|e| panic!("{}: {e}", raw.display()));
            cmd.arg("--rgb").arg(&raw).arg("--size").arg(img.width.to_string()).arg(img.height.to_string());
        }
    }
    let o = cmd.output().unwrap_or_else(|e| panic!("{}: {e}", script.display()));
    assert!(o.status.success(), "opencv_sift.py failed: {}", String::from_utf8_lossy(&o.stderr));
    let json_path = prefix.with_extension("json");
    let text = std::fs::read_to_string(&json_path).unwrap_or_else(|e| panic!("{}: {e}", json_path.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", json_path.display()));
    let field = |k: &str| v.get(k).unwrap_or_else(|| panic!("{}: no {k}", json_path.display()));
    let n = field("n").as_u64().unwrap_or_else(|| panic!("n")) as usize;
    assert_eq!(field("dim").as_u64(), Some(128));
    let keypoints: Vec<SiftKeypoint> = field("keypoints")
        .as_array()
        .unwrap_or_else(|| panic!("keypoints"))
        .iter()
        .map(|k| {
            let f = |i: usize| k.get(i).and_then(|x| x.as_f64()).unwrap_or_else(|| panic!("keypoint field {i}"));
            SiftKeypoint {
                x: f(0) as f32,
                y: f(1) as f32,
                size: f(2) as f32,
                angle_deg: f(3) as f32,
                response: f(4) as f32,
                octave: f(5) as i32,
            }
        })
        .collect();
    assert_eq!(keypoints.len(), n);
    let desc_path = dir.join(format!("{name}.desc.f32"));
    let bytes = std::fs::read(&desc_path).unwrap_or_else(|e| panic!("{}: {e}", desc_path.display()));
    assert_eq!(bytes.len(), n * 128 * 4);
    let mut descriptors: Vec<f32> =
        bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    for row in descriptors.chunks_exact_mut(128) {
        let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(f32::MIN_POSITIVE);
        row.iter_mut().for_each(|v| *v /= norm);
    }
    OpenCv {
        version: field("opencv").as_str().unwrap_or_default().to_string(),
        gray_sha256: field("gray_sha256").as_str().unwrap_or_default().to_string(),
        features: SiftFeatures { keypoints, descriptors },
    }
}

/// Keypoint-level agreement of two SIFT outputs on the same image.
#[derive(Debug)]
pub struct Agreement {
    /// Fraction of the reference keypoints with one of ours within the position and size
    /// tolerances.
    pub reference_found: f64,
    /// Fraction of ours with a reference keypoint within the tolerances.
    pub ours_found: f64,
    /// For each found reference keypoint, the smallest |angle difference| (degrees) among the
    /// candidates, and the descriptor cosine for that candidate.
    pub angle_diff_deg: Vec<f32>,
    pub cosine: Vec<f32>,
    /// Position difference (px) and relative size difference for those candidates.
    pub position_diff_px: Vec<f32>,
    pub size_diff_rel: Vec<f32>,
    /// Relative response difference, and whether the packed octave agrees in octave and layer.
    pub response_diff_rel: Vec<f32>,
    pub same_octave_layer: Vec<bool>,
}

fn grid(kps: &[SiftKeypoint]) -> HashMap<(i32, i32), Vec<usize>> {
    let mut g: HashMap<(i32, i32), Vec<usize>> = HashMap::new();
    for (i, k) in kps.iter().enumerate() {
        g.entry((k.x.floor() as i32, k.y.floor() as i32)).or_default().push(i);
    }
    g
}

fn candidates<'a>(
    g: &'a HashMap<(i32, i32), Vec<usize>>,
    kps: &'a [SiftKeypoint],
    k: &'a SiftKeypoint,
    pos_px: f32,
    size_rel: f32,
) -> impl Iterator<Item = usize> + 'a {
    let (cx, cy) = (k.x.floor() as i32, k.y.floor() as i32);
    (-1..=1).flat_map(move |dy| (-1..=1).map(move |dx| (cx + dx, cy + dy))).flat_map(move |cell| {
        g.get(&cell).into_iter().flatten().copied().filter(move |&i| {
            let o = &kps[i];
            (o.x - k.x).hypot(o.y - k.y) <= pos_px && (o.size / k.size - 1.0).abs() <= size_rel
        })
    })
}

pub fn angle_between(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Matches keypoints of `ours` and `reference` within `pos_px` and a relative size difference of
/// `size_rel`.
pub fn agreement(ours: &SiftFeatures, reference: &SiftFeatures, pos_px: f32, size_rel: f32) -> Agreement {
    let (gours, gref) = (grid(&ours.keypoints), grid(&reference.keypoints));
    let mut found = 0;
    let (mut angle_diff_deg, mut cosine) = (Vec::new(), Vec::new());
    let (mut position_diff_px, mut size_diff_rel) = (Vec::new(), Vec::new());
    let (mut response_diff_rel, mut same_octave_layer) = (Vec::new(), Vec::new());
    for (r, k) in reference.keypoints.iter().enumerate() {
        let best = candidates(&gours, &ours.keypoints, k, pos_px, size_rel).min_by(|&a, &b| {
            let (da, db) = (
                angle_between(ours.keypoints[a].angle_deg, k.angle_deg),
                angle_between(ours.keypoints[b].angle_deg, k.angle_deg),
            );
            da.total_cmp(&db).then(a.cmp(&b))
        });
        if let Some(o) = best {
            found += 1;
            angle_diff_deg.push(angle_between(ours.keypoints[o].angle_deg, k.angle_deg));
            cosine.push(dot(ours.descriptor(o), reference.descriptor(r)));
            let q = &ours.keypoints[o];
            position_diff_px.push((q.x - k.x).hypot(q.y - k.y));
            size_diff_rel.push((q.size / k.size - 1.0).abs());
            response_diff_rel.push((q.response / k.response - 1.0).abs());
            same_octave_layer.push(q.octave & 0xffff == k.octave & 0xffff);
        }
    }
    let ours_found = ours
        .keypoints
        .iter()
        .filter(|k| candidates(&gref, &reference.keypoints, k, pos_px, size_rel).next().is_some())
        .count();
    Agreement {
        reference_found: found as f64 / reference.keypoints.len().max(1) as f64,
        ours_found: ours_found as f64 / ours.keypoints.len().max(1) as f64,
        angle_diff_deg,
        cosine,
        position_diff_px,
        size_diff_rel,
        response_diff_rel,
        same_octave_layer,
    }
}

pub fn median(v: &[f32]) -> f32 {
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    if s.is_empty() { f32::NAN } else { s[s.len() / 2] }
}

/// Result of matching two images related by a known map.
#[derive(Debug)]
pub struct MatchStats {
    pub matches: usize,
    /// Fraction of mutual nearest neighbours whose keypoints agree with the map within 3 px.
    pub inlier_fraction: f64,
    /// Median |angle_b - angle_a - map angle| over the inliers, degrees.
    pub median_angle_error_deg: f32,
}

/// Keypoints of `a` that the map sends inside `b` (and of `b` whose preimage is inside `a`),
/// matched by mutual nearest neighbours on the descriptors, checked against the map.
pub fn match_under(
    a: &SiftFeatures,
    a_size: (u32, u32),
    b: &SiftFeatures,
    b_size: (u32, u32),
    map: &Rigid,
) -> MatchStats {
    let inside = |p: (f64, f64), (w, h): (u32, u32)| {
        let m = 4.0;
        p.0 >= m && p.1 >= m && p.0 <= w as f64 - 1.0 - m && p.1 <= h as f64 - 1.0 - m
    };
    let ia: Vec<usize> = (0..a.keypoints.len())
        .filter(|&i| inside(map.apply((a.keypoints[i].x as f64, a.keypoints[i].y as f64)), b_size))
        .collect();
    let inv = map.inverse();
    let ib: Vec<usize> = (0..b.keypoints.len())
        .filter(|&i| inside(inv.apply((b.keypoints[i].x as f64, b.keypoints[i].y as f64)), a_size))
        .collect();
    let nearest = |from: &SiftFeatures, fi: usize, to: &SiftFeatures, cands: &[usize]| {
        let d = from.descriptor(fi);
        cands
            .iter()
            .copied()
            .max_by(|&x, &y| dot(d, to.descriptor(x)).total_cmp(&dot(d, to.descriptor(y))).then(y.cmp(&x)))
    };
    let (mut matches, mut good) = (0, 0);
    let mut angle_err = Vec::new();
    for &i in &ia {
        let Some(j) = nearest(a, i, b, &ib) else { continue };
        if nearest(b, j, a, &ia) != Some(i) {
            continue;
        }
        matches += 1;
        let (ka, kb) = (a.keypoints[i], b.keypoints[j]);
        let p = map.apply((ka.x as f64, ka.y as f64));
        if (p.0 - kb.x as f64).hypot(p.1 - kb.y as f64) < 3.0 {
            good += 1;
            angle_err.push(angle_between(kb.angle_deg, ka.angle_deg + map.angle_rad.to_degrees() as f32));
        }
    }
    MatchStats {
        matches,
        inlier_fraction: good as f64 / matches.max(1) as f64,
        median_angle_error_deg: median(&angle_err),
    }
}
