//! `ref-dataset`: the command-line front end of the UrbanScenes3D-Air benchmark.
//!
//! One module per subcommand under `commands/`; each turns its arguments into the library
//! crates' config structs, calls the libraries and prints what they return. Argument types
//! several commands share are in `args`, the progress bar in `progress`; commands never import
//! each other. Errors are one line on standard error; the exit code says what kind of error
//! it was (`exit`).

mod args;
mod commands;
mod exit;
mod progress;

use clap::{CommandFactory as _, Parser, Subcommand};
use std::process::ExitCode;

/// Drone visual place recognition under yaw rotation: scenes, rendering, evaluation.
#[derive(Debug, Parser)]
#[command(name = "ref-dataset", version, about, long_about = None, propagate_version = true, after_help = exit::HELP)]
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
    if let Some(path) = std::env::var_os(args::HDF5_CHILD) {
        return args::hdf5_child(std::path::Path::new(&path));
    }
    let cli = Cli::parse();
    exit::catching_panics(move || run(cli))
}

fn run(cli: Cli) -> ExitCode {
    // The test suite's way to check what a bug looks like to a user (`tests/cli.rs`).
    if std::env::var_os("REF_DATASET_TEST_PANIC").is_some() {
        panic!("REF_DATASET_TEST_PANIC is set");
    }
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
            eprintln!("error: {}", exit::message(&e));
            exit::code(&e).into()
        }
    }
}
