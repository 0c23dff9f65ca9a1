//! Running the `ref-dataset` binary from an integration test: `run` gives its output, `ok`
//! its standard output after asserting success, `fails` its standard error after asserting
//! the exit code ([`code`]: the table of `ref-dataset --help`). The binary's path is the test's
//! `env!("CARGO_BIN_EXE_ref-dataset")`. Slurm's array variables are removed so that a test run
//! inside a Slurm job does not shard (`--shard auto` reads them).

use std::process::{Command, Output};

/// The exit codes of `ref-dataset --help`.
pub mod code {
    /// A bug (a panic).
    pub const INTERNAL: i32 = 1;
    /// The command line.
    pub const USAGE: i32 = 2;
    /// An input: missing, unreadable, malformed or not what the command needs.
    pub const INPUT: i32 = 3;
    /// A file failing its checksum or verification.
    pub const DAMAGED: i32 = 4;
    /// An output that could not be written.
    pub const OUTPUT: i32 = 5;
    /// An output folder locked by a running process.
    pub const BUSY: i32 = 6;
}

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

/// The standard error of a run that must fail with exit code `code`.
pub fn expect_fail(code: i32, args: &[&str], o: &Output) -> String {
    assert_eq!(o.status.code(), Some(code), "ref-dataset {args:?} should fail with exit {code}: {o:?}");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs the binary and returns its standard output, asserting success.
pub fn ok(bin: &str, args: &[&str]) -> String {
    expect_ok(args, &run(bin, args))
}

/// Runs the binary and returns its standard error, asserting exit code `code`.
pub fn fails(bin: &str, code: i32, args: &[&str]) -> String {
    expect_fail(code, args, &run(bin, args))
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
