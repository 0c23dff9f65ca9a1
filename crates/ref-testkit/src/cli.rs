//! Running the `ref-dataset` binary from an integration test: `run` gives its output, `ok`
//! its standard output after asserting success, `fails` its standard error after asserting
//! the usage/input exit status 2. The binary's path is the test's
//! `env!("CARGO_BIN_EXE_ref-dataset")`. Slurm's array variables are removed so that a test run
//! inside a Slurm job does not shard (`--shard auto` reads them).

use std::process::{Command, Output};

/// The binary run with `args`, its outputs captured.
pub fn run(bin: &str, args: &[&str]) -> Output {
    command(bin, args).output().unwrap_or_else(|e| panic!("cannot run {bin}: {e}"))
}

/// The command that [`run`] runs, to be started another way.
pub fn command(bin: &str, args: &[&str]) -> Command {
    let mut c = Command::new(bin);
    c.env_remove("SLURM_ARRAY_TASK_ID").env_remove("SLURM_ARRAY_TASK_COUNT").args(args);
    c
}

/// The standard output of a run that must succeed.
pub fn expect_ok(args: &[&str], o: &Output) -> String {
    assert!(o.status.success(), "ref-dataset {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The standard error of a run that must fail with exit status 2.
pub fn expect_fail(args: &[&str], o: &Output) -> String {
    assert_eq!(o.status.code(), Some(2), "ref-dataset {args:?} should fail with exit 2: {o:?}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs the binary and returns its standard output, asserting success.
pub fn ok(bin: &str, args: &[&str]) -> String {
    expect_ok(args, &run(bin, args))
}

/// Runs the binary and returns its standard error, asserting exit status 2.
pub fn fails(bin: &str, args: &[&str]) -> String {
    expect_fail(args, &run(bin, args))
}

/// The smallest training run the tests use, without `--out` and `--steps`: RoRD-style on 48 px
/// crops of 64x48 renders, one pair a step, a checkpoint after every step.
pub const TINY_TRAIN: [&str; 12] = [
    "train",
    "--arch",
    "rord-style",
    "--crop",
    "48",
    "--render-size",
    "64x48",
    "--batch",
    "1",
    "--checkpoint-every",
    "1",
    "--quiet",
];
