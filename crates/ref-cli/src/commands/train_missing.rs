//! `ref-dataset train` in a binary built without the `train` feature: the subcommand stays (so
//! `--help`, completions and scripts see the same commands) and says how to get it. Training
//! pulls in burn's autodiff stack, which the benchmark itself does not need.

use anyhow::Result;
use clap::Args;

/// The command that builds a binary with training, said in the error.
pub const BUILD_WITH_TRAINING: &str = "cargo build --release --features train";

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The arguments of a build with training (`--features train`); see `docs/training.md`.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    pub rest: Vec<String>,
}

/// Always a usage error (exit 2): this build cannot train.
pub fn run(_args: &TrainArgs) -> Result<()> {
    Err(crate::exit::usage_error(format!(
        "this ref-dataset was built without training (burn's autodiff is left out of the \
         default build): build it with `{BUILD_WITH_TRAINING}` (or `cargo install --path \
         crates/ref-cli --features train`)"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn says_how_to_build_with_training_and_exits_2() {
        let e = run(&TrainArgs { rest: vec!["--arch".into(), "ref".into()] }).err().unwrap_or_else(|| panic!("ran"));
        assert_eq!(crate::exit::code(&e), crate::exit::Code::Usage);
        assert!(crate::exit::message(&e).contains(BUILD_WITH_TRAINING), "{}", crate::exit::message(&e));
    }
}
