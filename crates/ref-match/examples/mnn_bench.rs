//! Mutual nearest neighbours with the bf16 screen (`mutual_nearest_neighbours`, on CPUs with
//! AVX-512 BF16) against the plain fp32 product (`mutual_nearest_neighbours_fp32`), on the same
//! descriptors, alternating, for the keypoint count and descriptor sizes of the benchmark's
//! methods. Prints the medians and their ratio and checks that the matches are the same.
//!
//! `cargo run --release -p ref-match --example mnn_bench -- [--keypoints 2048] [--repeats 15] [--threads 1]
//! [--features A.safetensors B.safetensors ...]`: `--features` times stored feature files
//! instead (the first against each of the others).
use rand::{Rng, SeedableRng};
use ref_match::{MatchConfig, mutual_nearest_neighbours, mutual_nearest_neighbours_fp32};

fn unit_rows(rng: &mut rand_pcg::Pcg64, n: usize, dim: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n * dim).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    for r in v.chunks_mut(dim) {
        let s = r.iter().map(|x| x * x).sum::<f32>().sqrt();
        r.iter_mut().for_each(|x| *x /= s);
    }
    v
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut n, mut repeats, mut threads) = (2048usize, 15usize, 1usize);
    let mut files: Vec<String> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--keypoints" => n = value()?.parse()?,
            "--repeats" => repeats = value()?.parse()?,
            "--threads" => threads = value()?.parse()?,
            "--features" => {
                files.push(value()?);
                files.extend(args.by_ref());
            }
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let cfg = MatchConfig::default();
    println!("| descriptor | fp32 product | bf16 screen | screen / fp32 | matches |");
    println!("|---|---:|---:|---:|---:|");
    let mut cases: Vec<(String, Vec<f32>, Vec<f32>, usize)> = Vec::new();
    if files.is_empty() {
        for dim in [32usize, 64, 128] {
            let mut rng = rand_pcg::Pcg64::seed_from_u64(dim as u64);
            cases.push((format!("{n} x {n} x {dim}"), unit_rows(&mut rng, n, dim), unit_rows(&mut rng, n, dim), dim));
        }
    } else {
        let read = |p: &str| ref_features::read_features(std::path::Path::new(p)).map(|f| f.features);
        let first = read(&files[0])?;
        for other in &files[1..] {
            let b = read(other)?;
            let what = format!("{} x {} x {} (stored)", first.keypoints.len(), b.keypoints.len(), b.dim);
            cases.push((what, first.descriptors.clone(), b.descriptors, first.dim));
        }
    }
    for (what, a, b, dim) in cases {
        let (mut plain, mut screened) = (Vec::new(), Vec::new());
        let mut count = 0;
        for _ in 0..repeats {
            let t = std::time::Instant::now();
            let x = pool.install(|| mutual_nearest_neighbours_fp32(&a, &b, dim, &cfg))?;
            plain.push(t.elapsed().as_secs_f64() * 1e3);
            let t = std::time::Instant::now();
            let y = pool.install(|| mutual_nearest_neighbours(&a, &b, dim, &cfg))?;
            screened.push(t.elapsed().as_secs_f64() * 1e3);
            if x != y {
                return Err(format!("{what}: the screen's matches differ").into());
            }
            count = x.len();
        }
        let (p, s) = (median(plain), median(screened));
        println!("| {what} | {p:.2} ms | {s:.2} ms | {:.2} | {count}, equal |", s / p);
    }
    Ok(())
}
