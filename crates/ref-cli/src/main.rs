//! `ref-dataset`: the command-line front end of the UrbanScenes3D-Air benchmark.
//!
//! One module per subcommand under `commands/`; each turns its arguments into the library
//! crates' config structs, calls the libraries and prints what they return. Argument types
//! several commands share are in `args`, the progress bar in `progress`; commands never import
//! each other. Any error exits with code 2.

mod args;
mod commands;
mod progress;

use clap::{CommandFactory as _, Parser, Subcommand};
use std::process::ExitCode;

/// Drone visual place recognition under yaw rotation: scenes, rendering, evaluation.
#[derive(Debug, Parser)]
#[command(name = "ref-dataset", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect, import and generate scenes.
    #[command(subcommand)]
    Scene(commands::scene::SceneCommand),
    /// Plan and draw drone trajectories.
    #[command(subcommand)]
    Traj(commands::traj::TrajCommand),
    /// Render a trajectory with a camera rig into an indexed image set.
    Render(commands::render::RenderArgs),
    /// Flight conditions (light, camera, air, viewpoint): the presets `render --conditions`
    /// takes.
    #[command(subcommand)]
    Conditions(commands::conditions::ConditionsCommand),
    /// Write the benchmark archive (.tar.zst) and/or an MCAP file for Foxglove.
    Publish(commands::publish::PublishArgs),
    /// Check an archive, an MCAP file or a dataset folder against its checksums.
    Verify(commands::publish::VerifyArgs),
    /// Export poses and pairs for other tools (COLMAP, hloc).
    #[command(subcommand)]
    Export(commands::publish::ExportCommand),
    /// The benchmark: recall per yaw angle for one or more methods.
    Eval(commands::eval::EvalArgs),
    /// Match one pair of images and draw the matches.
    Match(commands::eval::MatchArgs),
    /// Rotated-pair mean matching accuracy (HPatches folders or rendered pairs).
    Mma(commands::eval::MmaArgs),
    /// Local features for images: one feature file (safetensors) per image.
    Extract(commands::extract::ExtractArgs),
    /// Train ReF or the RoRD-style baseline on rendered pairs (resumable).
    Train(commands::train::TrainArgs),
    /// The method presets (extractors, weights, settings) `eval --method` takes.
    Methods(commands::methods::MethodsArgs),
    /// Shell completions (bash, zsh, fish, elvish, powershell) on standard output.
    Completions(commands::shell::CompletionsArgs),
    /// The manual pages (roff): `ref-dataset.1` on standard output, or one page per command
    /// into a folder with `--out`.
    Man(commands::shell::ManArgs),
    /// Benchmarks (rasteriser throughput, feature extraction).
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Scene(c) => commands::scene::run(c),
        Command::Traj(c) => commands::traj::run(c),
        Command::Render(a) => commands::render::run(&a),
        Command::Conditions(c) => commands::conditions::run(c),
        Command::Publish(a) => commands::publish::publish(&a),
        Command::Verify(a) => commands::publish::verify(&a),
        Command::Export(c) => commands::publish::export(&c),
        Command::Eval(a) => commands::eval::run(&a),
        Command::Match(a) => commands::eval::match_pair(&a),
        Command::Mma(a) => commands::eval::mma(&a),
        Command::Extract(a) => commands::extract::run(&a),
        Command::Train(a) => commands::train::run(&a),
        Command::Methods(a) => commands::methods::run(&a),
        Command::Completions(a) => commands::shell::completions(&a, Cli::command()),
        Command::Man(a) => commands::shell::man(&a, Cli::command()),
        Command::Bench(c) => commands::bench::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::from(2)
        }
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message so far
/// already ends with (library errors often show their source in their own text, so anyhow's
/// `{:#}` would repeat it: "scene is empty: ...: scene is empty: ...").
fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        #[derive(Debug)]
        struct Inner;
        impl std::fmt::Display for Inner {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("inner problem")
            }
        }
        impl std::error::Error for Inner {}
        #[derive(Debug)]
        struct Outer(Inner);
        impl std::fmt::Display for Outer {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "f.obj: {}", self.0)
            }
        }
        impl std::error::Error for Outer {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.0)
            }
        }
        let e = anyhow::Error::new(Outer(Inner)).context("loading f.obj");
        assert_eq!(super::message(&e), "loading f.obj: f.obj: inner problem");
        let plain = anyhow::anyhow!("no such file").context("reading x");
        assert_eq!(super::message(&plain), "reading x: no such file");
    }
}
