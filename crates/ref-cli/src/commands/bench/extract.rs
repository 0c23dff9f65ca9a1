//! `ref-dataset bench extract`: feature-extraction time per image for one method, on given
//! images, after one warm-up run; the peer is `bench/torch_extract.py` on the same images.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use serde::Serialize;

use crate::args::ExtractorArgs;
use ref_eval::cache::read_image;

#[derive(Debug, Args)]
pub struct ExtractBenchArgs {
    #[command(flatten)]
    pub extractor: ExtractorArgs,
    /// Images to time (PNG or JPEG).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Timed passes over the images (after one warm-up pass).
    #[arg(long, default_value_t = 5)]
    pub repeats: u32,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// With `--precision bf16`: also time the fp32 network (alternating, image by image) and
    /// report how far the bf16 features are from fp32's: keypoints at the same position,
    /// moved, missing; descriptor cosines and score differences of the kept ones.
    #[arg(long)]
    pub against_fp32: bool,
}

/// How bf16 features differ from fp32's on the same images (`a` is fp32, `b` bf16).
#[derive(Debug, Serialize)]
struct Drift {
    /// fp32 time per image (median) over bf16's.
    fp32_per_image_s_median: f64,
    /// bf16's median time over fp32's.
    time_ratio: f64,
    #[serde(flatten)]
    features: ref_features::FeatureDrift,
}

#[derive(Debug, Serialize)]
struct Report {
    method: String,
    images: usize,
    width: u32,
    height: u32,
    threads: usize,
    repeats: u32,
    load_s: f64,
    per_image_s_median: f64,
    per_image_s_min: f64,
    images_per_s: f64,
    keypoints_per_image: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    against_fp32: Option<Drift>,
}

pub fn run(a: &ExtractBenchArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let extractor = a.extractor.build()?;
    let load_s = t0.elapsed().as_secs_f64();
    let twin = if a.against_fp32 {
        if a.extractor.precision != crate::args::PrecisionArg::Bf16 {
            crate::exit::usage!("--against-fp32 compares a --precision bf16 network with its fp32 twin");
        }
        let mut fp32 = a.extractor.clone();
        fp32.precision = crate::args::PrecisionArg::Fp32;
        Some(fp32.build()?)
    } else {
        None
    };
    let images = a.images.iter().map(|p| read_image(p)).collect::<Result<Vec<_>, _>>()?;
    let mut keypoints = 0usize;
    let mut compared = Vec::new();
    for img in &images {
        let f = extractor.extract(img)?;
        keypoints += f.len();
        if let Some(t) = &twin {
            compared.push((t.extract(img)?, f));
        }
    }
    let (mut times, mut twin_times) = (Vec::new(), Vec::new());
    for _ in 0..a.repeats.max(1) {
        for img in &images {
            let t = Instant::now();
            std::hint::black_box(extractor.extract(img)?);
            times.push(t.elapsed().as_secs_f64());
            if let Some(x) = &twin {
                let t = Instant::now();
                std::hint::black_box(x.extract(img)?);
                twin_times.push(t.elapsed().as_secs_f64());
            }
        }
    }
    times.sort_by(f64::total_cmp);
    twin_times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let drift = twin.as_ref().map(|_| {
        let fp32_median = twin_times[twin_times.len() / 2];
        Drift {
            fp32_per_image_s_median: fp32_median,
            time_ratio: median / fp32_median,
            features: ref_features::FeatureDrift::of(compared.iter().map(|(a, b)| (a, b))),
        }
    });
    let r = Report {
        method: extractor.method().into(),
        images: images.len(),
        width: images[0].width,
        height: images[0].height,
        threads: rayon::current_num_threads(),
        repeats: a.repeats.max(1),
        load_s,
        per_image_s_median: median,
        per_image_s_min: times[0],
        images_per_s: 1.0 / median,
        keypoints_per_image: keypoints as f64 / images.len() as f64,
        against_fp32: drift,
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "{}: {} image(s) {}x{}, {} threads: {:.1} ms/image median ({:.1} min), {:.2} images/s, {:.0} keypoints/image, load {:.2} s",
            r.method,
            r.images,
            r.width,
            r.height,
            r.threads,
            1e3 * median,
            1e3 * r.per_image_s_min,
            r.images_per_s,
            r.keypoints_per_image,
            load_s
        );
        if let Some(Drift { fp32_per_image_s_median, time_ratio, features: d }) = &r.against_fp32 {
            println!(
                "against fp32: {:.1} ms/image median, bf16/fp32 time {:.3}; keypoints {} (fp32 {}): {} at the same position, {} moved by at most 1 px, {} new; descriptor cosine min {:.5} mean {:.6}; largest relative score change {:.2e}",
                1e3 * fp32_per_image_s_median,
                time_ratio,
                d.keypoints_b,
                d.keypoints_a,
                d.same_position,
                d.within_1px,
                d.new,
                d.cosine_min,
                d.cosine_mean,
                d.score_rel_max
            );
        }
    }
    Ok(())
}
