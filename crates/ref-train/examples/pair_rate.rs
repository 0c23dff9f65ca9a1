//! Pairs per second at a preset's default size: `cargo run --release -p ref-train --example
//! pair_rate -- [ref|rord] [pairs] [plain|random] [recipe] [DUMP_DIR]`. `random` draws
//! flight conditions per view (`train --conditions random`), `recipe` uses the training
//! recipe's sizes (640 x 480 renders, 128 x 128 crops), `DUMP_DIR` receives the pairs as a
//! pair folder. The first pair (which builds a city) is timed apart.

use std::time::Instant;

use ref_train::data::{ConditionsConfig, DataConfig, PairSource, flow_colour_error, write_pairs};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let preset = args.next().unwrap_or_else(|| "ref".into());
    let n: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(32);
    let random = args.next().is_some_and(|s| s == "random");
    let recipe = args.next().is_some_and(|s| s == "recipe");
    let dump = args.next();
    let mut config = DataConfig::preset(&preset).ok_or("unknown preset")?;
    if random {
        config.conditions = ConditionsConfig::random();
        config.tint.enabled = false;
    }
    if recipe {
        (config.view.render_width, config.view.render_height) = (640, 480);
        (config.view.crop_width, config.view.crop_height) = (128, 128);
    }
    // One city, so the rate is that of pairs, not of city generation.
    config.cities.seeds.truncate(1);
    let source = PairSource::new(config, 1)?;
    let t = Instant::now();
    source.pair(0)?;
    println!("first pair (city generation included): {:.2} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let mut valid = 0.0;
    let mut error = 0.0;
    use rayon::prelude::*;
    let pairs: Vec<_> = (1..=n).into_par_iter().map(|i| source.pair(i)).collect::<Result<_, _>>()?;
    let seconds = t.elapsed().as_secs_f64();
    for p in &pairs {
        valid += p.info.counts.valid_fraction();
        error += flow_colour_error(&p.a, &p.b, &p.flow).map_or(0.0, |e| e.mean);
    }
    println!(
        "{preset}: {n} pairs of {}x{} in {seconds:.2} s = {:.1} pairs/s on {} threads; mean valid fraction {:.2}, mean colour error {:.2}",
        pairs[0].a.width,
        pairs[0].a.height,
        n as f64 / seconds,
        rayon::current_num_threads(),
        valid / n as f64,
        error / n as f64
    );
    if let Some(dir) = dump {
        write_pairs(&source, std::path::Path::new(&dir), n.min(16), 0)?;
        println!("wrote {} pairs to {dir}", n.min(16));
    }
    Ok(())
}
