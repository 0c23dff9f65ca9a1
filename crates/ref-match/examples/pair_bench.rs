//! Per-pair matching + RANSAC, ours against OpenCV (`bench/opencv_match.py`) on the same
//! keypoints and descriptors, interleaved in one run.
//!
//! ```text
//! cargo run --release -p ref-match --example pair_bench -- \
//!     [--python PY] [--keypoints 2000] [--dim 128] [--planted 0.5] [--threads 2] \
//!     [--rounds 7] [--repeats 5]
//! ```
//!
//! The pair: `--keypoints` keypoints per image, 640 x 480; a fraction `--planted` of the
//! reference keypoints are query keypoints moved by a random homography (1 px noise) with
//! descriptors that are noisy copies (similarity about 0.87), the rest random. Each round times
//! `--repeats` pairs on our side (mutual nearest neighbours, keypoint gathering, RANSAC
//! homography with RoRD's settings, in a rayon pool of `--threads`) and then starts the peer,
//! which times as many with `cv2.BFMatcher(NORM_L2, crossCheck=True)` + `cv2.findHomography`
//! (`cv2.setNumThreads(--threads)`); the side that goes first alternates. Prints the medians
//! over all repeats and the ratio. `PY` defaults to `$REF_PYTHON`, else `python3`.
//!
//! `--planted 0` is a wrong pair (a wrong retrieval candidate, most of what an evaluation
//! scores): random descriptors and keypoints, whose mutual nearest neighbours (about half the
//! keypoints) have almost no geometric consensus, so both RANSACs run all their iterations;
//! `--keypoints 1000` gives about 500 correspondences. `examples/ransac_bench.rs` times our
//! RANSAC alone on such data.

use ref_testkit::matching as common;

use common::*;
use rand::Rng;
use ref_match::{Correspondence, MatchConfig, RansacConfig, mutual_nearest_neighbours, verify};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

struct Args {
    python: PathBuf,
    keypoints: usize,
    dim: usize,
    planted: f64,
    threads: usize,
    rounds: usize,
    repeats: usize,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        python: std::env::var_os("REF_PYTHON").map(PathBuf::from).unwrap_or_else(|| "python3".into()),
        keypoints: 2000,
        dim: 128,
        planted: 0.5,
        threads: 2,
        rounds: 7,
        repeats: 5,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let num = |v: &str| v.parse::<usize>().map_err(|e| format!("{flag} {v}: {e}"));
        match flag.as_str() {
            "--python" => a.python = value.into(),
            "--keypoints" => a.keypoints = num(&value)?,
            "--dim" => a.dim = num(&value)?,
            "--planted" => a.planted = value.parse().map_err(|e| format!("{flag} {value}: {e}"))?,
            "--threads" => a.threads = num(&value)?,
            "--rounds" => a.rounds = num(&value)?,
            "--repeats" => a.repeats = num(&value)?,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    Ok(a)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pair_bench: {e}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<(), String> {
    let args = parse()?;
    let (n, dim) = (args.keypoints, args.dim);
    let planted = (n as f64 * args.planted) as usize;
    let (da, db) = planted_descriptors(2024, n, n, dim, planted, 0.05);
    let mut rng = rng(2025);
    let h = random_homography(&mut rng);
    let ka: Vec<[f32; 2]> =
        (0..n).map(|_| [rng.random_range(0.0..WIDTH) as f32, rng.random_range(0.0..HEIGHT) as f32]).collect();
    let kb: Vec<[f32; 2]> = (0..n)
        .map(|j| {
            if j < planted {
                let p = ka[(j * 7919) % n];
                let [x, y] = apply(&h, [f64::from(p[0]), f64::from(p[1])]);
                [(x + normal(&mut rng)) as f32, (y + normal(&mut rng)) as f32]
            } else {
                [rng.random_range(0.0..WIDTH) as f32, rng.random_range(0.0..HEIGHT) as f32]
            }
        })
        .collect();

    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let file = dir.path().join("pair.bin");
    let (fa, fb): (Vec<f32>, Vec<f32>) =
        (ka.iter().flatten().copied().collect(), kb.iter().flatten().copied().collect());
    write_peer_file(
        &file,
        serde_json::json!({"threshold": 8.0, "max_iters": 10000, "confidence": 0.99}),
        &[
            Array::F32("query", &da, [n, dim]),
            Array::F32("train", &db, [n, dim]),
            Array::F32("kp_query", &fa, [n, 2]),
            Array::F32("kp_train", &fb, [n, 2]),
        ],
    );

    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build().map_err(|e| e.to_string())?;
    let config = RansacConfig::default();
    let one_pair = || -> Result<(f64, f64, usize, usize), String> {
        let t0 = Instant::now();
        let matches = mutual_nearest_neighbours(&da, &db, dim, &MatchConfig::default()).map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        let c: Vec<Correspondence> = matches
            .iter()
            .map(|m| {
                let (p, q) = (ka[m.query as usize], kb[m.reference as usize]);
                Correspondence { a: [f64::from(p[0]), f64::from(p[1])], b: [f64::from(q[0]), f64::from(q[1])] }
            })
            .collect();
        let v = verify(&c, &config).map_err(|e| e.to_string())?;
        let t2 = Instant::now();
        let inliers = v.map_or(0, |v| v.inliers.len());
        Ok(((t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64(), matches.len(), inliers))
    };
    pool.install(one_pair)?;

    let (mut ours, mut ours_mnn, mut ours_ransac) = (Vec::new(), Vec::new(), Vec::new());
    let (mut peer, mut peer_bf, mut peer_ransac) = (Vec::new(), Vec::new(), Vec::new());
    let (mut counts, mut peer_counts) = ((0, 0), (0, 0));
    let mut version = String::new();
    for round in 0..args.rounds {
        for side in [round % 2, 1 - round % 2] {
            if side == 0 {
                for _ in 0..args.repeats {
                    let (m, r, nm, ni) = pool.install(one_pair)?;
                    ours.push(m + r);
                    ours_mnn.push(m);
                    ours_ransac.push(r);
                    counts = (nm, ni);
                }
            } else {
                let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../bench/opencv_match.py");
                let o = std::process::Command::new(&args.python)
                    .arg(script)
                    .arg("--peer")
                    .arg(&file)
                    .args(["--repeats", &args.repeats.to_string(), "--threads", &args.threads.to_string()])
                    .output()
                    .map_err(|e| format!("{}: {e}", args.python.display()))?;
                if !o.status.success() {
                    return Err(format!("peer failed: {}", String::from_utf8_lossy(&o.stderr)));
                }
                let j: serde_json::Value = serde_json::from_slice(&o.stdout).map_err(|e| e.to_string())?;
                let list = |k: &str| -> Vec<f64> {
                    j[k].as_array().map(|a| a.iter().filter_map(|v| v.as_f64()).collect()).unwrap_or_default()
                };
                peer.extend(list("times_s"));
                peer_bf.extend(list("bf_s"));
                peer_ransac.extend(list("ransac_s"));
                peer_counts =
                    (j["matches"].as_u64().unwrap_or(0) as usize, j["inliers"].as_u64().unwrap_or(0) as usize);
                version = j["cv2"].as_str().unwrap_or("?").to_string();
            }
        }
    }
    let (o, p) = (median(&mut ours), median(&mut peer));
    let (pm, pr) = (median(&mut peer_bf), median(&mut peer_ransac));
    let (om, or) = (median(&mut ours_mnn), median(&mut ours_ransac));
    println!(
        "pair: {n} x {n} keypoints, {dim}-D, {planted} planted; {} threads; {} rounds x {} repeats, medians",
        args.threads, args.rounds, args.repeats
    );
    println!(
        "ours:   {:8.3} ms  (mnn {:.3} ms, gather + ransac {:.3} ms)  {} matches, {} inliers",
        o * 1e3,
        om * 1e3,
        or * 1e3,
        counts.0,
        counts.1
    );
    println!(
        "opencv: {:8.3} ms  (BFMatcher {:.3} ms, findHomography {:.3} ms)  {} matches, {} inliers  (cv2 {version})",
        p * 1e3,
        pm * 1e3,
        pr * 1e3,
        peer_counts.0,
        peer_counts.1
    );
    println!(
        "ratio ours / opencv: {:.3} (total), {:.3} (matching), {:.3} (ransac vs findHomography)",
        o / p,
        om / pm,
        or / pr
    );
    Ok(())
}
