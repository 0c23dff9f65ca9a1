//! `ref-dataset methods`: the built-in method presets (and any method files given), with the
//! extractors, weights and settings each resolves to.

use std::path::PathBuf;

use clap::Args;
use ref_methods::{MethodConfig, parse_method, presets};

#[derive(Debug, Args)]
pub struct MethodsArgs {
    /// Method files (.toml, .json) or `a+b` compositions to show besides the presets.
    pub extra: Vec<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What a method's extractors load when given no `--weights`.
fn default_weights(m: &MethodConfig) -> Vec<Option<PathBuf>> {
    m.extractors.iter().map(|e| e.resolved_weights().ok()).collect()
}

pub fn run(args: &MethodsArgs) -> anyhow::Result<()> {
    let mut all = presets();
    for e in &args.extra {
        all.push(parse_method(e)?);
    }
    if args.json {
        let list: Vec<serde_json::Value> = all
            .iter()
            .map(|m| {
                let mut v = serde_json::to_value(m).unwrap_or_default();
                v["default_weights"] = serde_json::to_value(default_weights(m)).unwrap_or_default();
                v
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
        return Ok(());
    }
    for m in &all {
        println!("{}: {}", m.name, m.description);
        for (e, w) in m.extractors.iter().zip(default_weights(m)) {
            let weights = match (e.kind, w) {
                (ref_methods::Kind::Sift, _) => "no weights".to_owned(),
                (_, Some(w)) => format!("weights {}", w.display()),
                (_, None) => "weights required (--weights)".to_owned(),
            };
            println!(
                "    {} ({weights}; top-k {}, {:?} scales, {:?} descriptors)",
                e.kind.name(),
                e.top_k.map_or("per run (--top-k)".to_owned(), |k| k.to_string()),
                e.scales,
                e.descriptors
            );
        }
    }
    println!("\nAny a+b+... of ref, rord, r2d2 and sift is their ensemble; a .toml or .json method file is a method.");
    Ok(())
}
