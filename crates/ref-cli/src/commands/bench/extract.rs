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
}

pub fn run(a: &ExtractBenchArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let extractor = a.extractor.build()?;
    let load_s = t0.elapsed().as_secs_f64();
    let images = a.images.iter().map(|p| read_image(p)).collect::<Result<Vec<_>, _>>()?;
    let mut keypoints = 0usize;
    for img in &images {
        keypoints += extractor.extract(img)?.len();
    }
    let mut times = Vec::new();
    for _ in 0..a.repeats.max(1) {
        for img in &images {
            let t = Instant::now();
            std::hint::black_box(extractor.extract(img)?);
            times.push(t.elapsed().as_secs_f64());
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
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
    }
    Ok(())
}
