//! RANSAC alone on a wrong image pair: `--correspondences` uncorrelated correspondences
//! (both points uniform in 640 x 480), RoRD's settings, so that all 10000 iterations run.
//!
//! ```text
//! cargo run --release -p ref-match --example ransac_bench -- \
//!     [--correspondences 500] [--model homography|fundamental] [--repeats 100] [--seed 17] \
//!     [--verifier lo_ransac|pydegensac]
//! ```
//!
//! With `RANSAC_BENCH_DUMP=FILE` the correspondences are written there as JSON (`{"a": [[x, y],
//! ...], "b": [...]}`), for `bench/pydegensac_time.py` to time pydegensac on the same points.
//!
//! Prints the median wall-clock time per `verify` call, the mean thread CPU time per call (from
//! `/proc/thread-self/schedstat`, which leaves out time spent descheduled on a loaded machine
//! but may tick coarsely, hence the mean over all repeats; `n/a` elsewhere), and a digest of the result (model bits, inliers, iterations), so
//! that two builds can be checked to compute the same thing. Uses only the public API, so it
//! builds against older versions of the crate too.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use ref_match::{Correspondence, GeometricModel, RansacConfig, verify};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ransac_bench: {e}");
            ExitCode::from(2)
        }
    }
}

/// CPU time of this thread so far, seconds (Linux).
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn run() -> Result<(), String> {
    let (mut n, mut repeats, mut seed, mut model) = (500usize, 100usize, 17u64, GeometricModel::Homography);
    let mut verifier = "lo_ransac".to_string();
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let bad = |e: std::num::ParseIntError| format!("{flag} {value}: {e}");
        match flag.as_str() {
            "--correspondences" => n = value.parse().map_err(bad)?,
            "--repeats" => repeats = value.parse().map_err(bad)?,
            "--seed" => seed = value.parse().map_err(bad)?,
            "--model" => {
                model = match value.as_str() {
                    "homography" => GeometricModel::Homography,
                    "fundamental" => GeometricModel::Fundamental,
                    _ => return Err(format!("--model {value}: homography or fundamental")),
                }
            }
            "--verifier" => verifier = value,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut point = || [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
    let data: Vec<Correspondence> = (0..n).map(|_| Correspondence { a: point(), b: point() }).collect();
    // Through serde, so that the default settings build against versions without `verifier`.
    let mut config = RansacConfig { model, ..Default::default() };
    if verifier != "lo_ransac" {
        let mut v = serde_json::to_value(config).map_err(|e| e.to_string())?;
        v["verifier"] = serde_json::Value::String(verifier.clone());
        config = serde_json::from_value(v).map_err(|e| format!("--verifier {verifier}: {e}"))?;
    }
    if let Some(path) = std::env::var_os("RANSAC_BENCH_DUMP") {
        let a: Vec<[f64; 2]> = data.iter().map(|c| c.a).collect();
        let b: Vec<[f64; 2]> = data.iter().map(|c| c.b).collect();
        std::fs::write(&path, serde_json::json!({"a": a, "b": b}).to_string()).map_err(|e| e.to_string())?;
    }

    let mut digest = DefaultHasher::new();
    let mut wall = Vec::new();
    let mut summary = String::new();
    let mut cpu_start = None;
    for k in 0..=repeats {
        let t0 = Instant::now();
        let v = verify(&data, &config).map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        if k == 0 {
            cpu_start = thread_cpu_s();
            // Warm-up; its result is the digest.
            if let Some(v) = &v {
                v.model.map(f64::to_bits).hash(&mut digest);
                v.inliers.hash(&mut digest);
                v.iterations.hash(&mut digest);
                summary = format!("{} iterations, {} inliers", v.iterations, v.inliers.len());
                if std::env::var_os("RANSAC_BENCH_PRINT").is_some() {
                    println!("model {:?}\ninliers {:?}", v.model, v.inliers);
                }
            }
            continue;
        }
        wall.push((t1 - t0).as_secs_f64());
    }
    let cpu = match (cpu_start, thread_cpu_s()) {
        (Some(c0), Some(c1)) if repeats > 0 => format!("{:.3} ms", (c1 - c0) / repeats as f64 * 1e3),
        _ => "n/a".to_string(),
    };
    println!(
        "{model:?} ({verifier}), {n} uncorrelated correspondences, {repeats} repeats: median wall {:.3} ms, mean cpu {cpu}; \
         {summary}; digest {:016x}",
        median(&mut wall) * 1e3,
        digest.finish()
    );
    Ok(())
}
