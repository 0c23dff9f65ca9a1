//! SIFT throughput on a 640x480 crop of the Aukerman orthomosaic, in images per second, with 2
//! rayon threads; then, when a Python with cv2 is there (`REF_PYTHON`, else `python3`), ours and
//! OpenCV's `cv2.SIFT` (`cv2.setNumThreads(2)`) on the same pixels, timed in interleaved rounds
//! (the medians are reported, the machine being noisy).
//!
//! `cargo bench -p ref-sift`; `REF_SIFT_PEER_ROUNDS` sets the interleaved rounds (default 7).

use criterion::{Criterion, Throughput};
use ref_features::RgbImage;
use ref_sift::{GrayImage, Sift, SiftConfig};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

const THREADS: usize = 2;
const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/helpers/opencv_sift.py");

fn image() -> Option<RgbImage> {
    let path =
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/assets/aukerman/aukerman_orthomosaic.png"));
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!("skipped: ../shared not found ({})", path.display());
        return None;
    };
    let (w, h, data) =
        ref_dataset_format::image::decode_rgb8(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (x0, y0, cw, ch) = (200u32, 150u32, 640u32, 480u32);
    assert!(x0 + cw <= w && y0 + ch <= h);
    let mut crop = Vec::with_capacity((cw * ch * 3) as usize);
    for y in y0..y0 + ch {
        let start = ((y * w + x0) * 3) as usize;
        crop.extend_from_slice(&data[start..start + (cw * 3) as usize]);
    }
    RgbImage::new(cw, ch, crop)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// OpenCV's median time of `runs` calls (after a warm-up), in ms, from one peer process.
fn opencv_ms(python: &Path, rgb: &Path, img: &RgbImage, runs: usize) -> Option<(f64, u64)> {
    let out = std::process::Command::new(python)
        .arg(SCRIPT)
        .arg("--rgb")
        .arg(rgb)
        .args(["--size", &img.width.to_string(), &img.height.to_string()])
        .args(["--threads", &THREADS.to_string(), "--time", &runs.to_string()])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("opencv_sift.py failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    Some((v.get("median_ms")?.as_f64()?, v.get("n")?.as_u64()?))
}

fn peer_comparison(pool: &rayon::ThreadPool, sift: &Sift, img: &RgbImage) {
    let python = std::env::var_os("REF_PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into());
    let has_cv2 = std::process::Command::new(&python)
        .args(["-c", "import cv2, numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_cv2 {
        eprintln!("skipped: no Python with cv2 (set REF_PYTHON) for the OpenCV comparison");
        return;
    }
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let rgb = dir.path().join("bench.rgb");
    std::fs::write(&rgb, &img.data).unwrap_or_else(|e| panic!("{}: {e}", rgb.display()));
    let rounds: usize = std::env::var("REF_SIFT_PEER_ROUNDS").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let (mut ours, mut theirs) = (Vec::new(), Vec::new());
    let mut counts = (0, 0);
    for _ in 0..rounds {
        let runs: Vec<f64> = (0..3)
            .map(|_| {
                let t = Instant::now();
                let f = pool.install(|| sift.detect_and_compute(&GrayImage::from_rgb(img)));
                counts.0 = f.map(|f| f.keypoints.len()).unwrap_or(0);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ours.push(median(runs));
        let Some((ms, n)) = opencv_ms(&python, &rgb, img, 3) else { return };
        theirs.push(ms);
        counts.1 = n;
    }
    println!(
        "sift 640x480, {THREADS} threads, medians of {rounds} interleaved rounds (3 calls each): ours {:.1} ms ({} keypoints), \
         OpenCV {:.1} ms ({} keypoints); ratio {:.2}",
        median(ours.clone()),
        counts.0,
        median(theirs.clone()),
        counts.1,
        median(ours) / median(theirs)
    );
}

fn main() {
    let Some(img) = image() else { return };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(THREADS).build().unwrap_or_else(|e| panic!("{e}"));
    let sift = Sift::new(SiftConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    let mut group = c.benchmark_group("sift");
    group.throughput(Throughput::Elements(1));
    group.bench_function("640x480 images (2 threads)", |b| {
        b.iter(|| pool.install(|| black_box(sift.detect_and_compute(&GrayImage::from_rgb(black_box(&img))))))
    });
    group.finish();
    c.final_summary();
    peer_comparison(&pool, &sift, &img);
}
