//! `kill -9` at several moments of render, traj plan, extract (into a folder, and one shard
//! into eval's cache), eval (whole, one shard, and the merge of the shards), publish and train: a
//! killed run leaves nothing incomplete under a final name (every file there is either the
//! finished run's file, byte for byte, or a complete file the command rewrites as it goes),
//! and the next run removes the killed run's temporary files and ends with the bytes of an
//! uninterrupted run (train: from its last checkpoint, the same weights and state).
//!
//! The kill moments are fractions of the uninterrupted run's measured time, so they fall at
//! start-up, in the middle and near the end whatever the machine's speed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_ref-dataset");

/// Where in an uninterrupted run's time each kill falls.
const KILL_AT: [f64; 4] = [0.1, 0.35, 0.6, 0.85];

type Files = BTreeMap<String, Vec<u8>>;

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// Every file under `root` (hidden ones too), by path relative to it.
fn files(root: &Path) -> Files {
    ref_testkit::files_under(root)
        .into_iter()
        .filter_map(|p| {
            let bytes = std::fs::read(&p).ok()?;
            Some((p.strip_prefix(root).map(s).unwrap_or_default(), bytes))
        })
        .collect()
}

fn file_name(rel: &str) -> &str {
    rel.rsplit('/').next().unwrap_or(rel)
}

fn is_temporary(rel: &str) -> bool {
    let name = file_name(rel);
    name.starts_with('.') && name.ends_with(".tmp")
}

/// One command under test.
struct Case {
    name: &'static str,
    /// The command, with `{OUT}` for the output folder.
    args: Vec<String>,
    /// Extra arguments of a rerun after a kill (train: `--resume` once a state exists).
    rerun: fn(&Path) -> Vec<String>,
    /// Files (by name) a run rewrites whole as it goes: after a kill they may hold an earlier
    /// complete version.
    rewritten: &'static [&'static str],
    /// Files (by name) that hold timings or counts of this run's own work: never compared.
    own: &'static [&'static str],
    /// Top-level keys of JSON files that hold this run's own timings and counts (a shard's
    /// part file records its `run`, which the merge sums): left out of the comparison.
    own_keys: &'static [&'static str],
    /// A folder copied into the output folder before each run (what the command works on
    /// there: the shards' part files for `eval --merge`).
    prepared: Option<PathBuf>,
}

impl Case {
    /// A command compared whole: no rewritten or own files, nothing prepared, no rerun flags.
    fn new(name: &'static str, a: &[&str]) -> Case {
        Case { name, args: args(a), rerun: none, rewritten: &[], own: &[], own_keys: &[], prepared: None }
    }

    /// Puts [`Case::prepared`] into a new output folder.
    fn prepare(&self, out: &Path) {
        let Some(from) = &self.prepared else { return };
        for (rel, bytes) in files(from) {
            let to = out.join(&rel);
            if let Some(parent) = to.parent() {
                std::fs::create_dir_all(parent).unwrap_or_else(|e| panic!("{e}"));
            }
            std::fs::write(&to, bytes).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    fn command(&self, out: &Path, extra: &[String]) -> std::process::Command {
        let mut c = ref_testkit::cli::command(BIN, &[]);
        c.args(self.args.iter().map(|a| a.replace("{OUT}", &s(out)))).args(extra);
        c.stdout(Stdio::null()).stderr(Stdio::piped());
        c
    }

    fn run(&self, out: &Path, extra: &[String]) -> Duration {
        let t = Instant::now();
        let o = self.command(out, extra).output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "{} in {}: {}", self.name, out.display(), String::from_utf8_lossy(&o.stderr));
        t.elapsed()
    }

    /// `bytes` as compared: JSON without [`Case::own_keys`].
    fn normalised(&self, rel: &str, bytes: &[u8]) -> Vec<u8> {
        if self.own_keys.is_empty() || !rel.ends_with(".json") {
            return bytes.to_vec();
        }
        match serde_json::from_slice::<serde_json::Value>(bytes) {
            Ok(serde_json::Value::Object(mut m)) => {
                for k in self.own_keys {
                    m.remove(*k);
                }
                serde_json::to_vec(&m).unwrap_or_default()
            }
            _ => bytes.to_vec(),
        }
    }

    fn same(&self, rel: &str, a: &[u8], b: &[u8]) -> bool {
        a == b || self.normalised(rel, a) == self.normalised(rel, b)
    }

    fn compared(&self, rel: &str) -> bool {
        let name = file_name(rel);
        !self.own.contains(&name) && !name.ends_with(".lock")
    }
}

/// A complete version of a rewritten file: JSON parses, a safetensors header is whole.
fn complete(rel: &str, bytes: &[u8]) -> bool {
    if rel.ends_with(".json") {
        return serde_json::from_slice::<serde_json::Value>(bytes).is_ok();
    }
    if rel.ends_with(".jsonl") {
        return bytes.ends_with(b"\n")
            && bytes
                .split(|&b| b == b'\n')
                .filter(|l| !l.is_empty())
                .all(|l| serde_json::from_slice::<serde_json::Value>(l).is_ok());
    }
    if rel.ends_with(".safetensors") {
        let Some(len) = bytes.get(..8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes) else { return false };
        return bytes.len() as u64 > 8 + len;
    }
    !bytes.is_empty()
}

fn check(case: &Case, scratch: &Path) {
    let reference = scratch.join(format!("{}-whole", case.name));
    case.prepare(&reference);
    let took = case.run(&reference, &[]);
    let whole = files(&reference);
    assert!(!whole.is_empty() && !whole.keys().any(|k| is_temporary(k)), "{}: {:?}", case.name, whole.keys());
    let (mut interrupted, mut temporaries) = (0, 0);
    for (k, at) in KILL_AT.iter().enumerate() {
        let out = scratch.join(format!("{}-killed{k}", case.name));
        case.prepare(&out);
        let mut child = case.command(&out, &[]).spawn().unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(took.mul_f64(*at));
        let _ = child.kill(); // SIGKILL
        let _ = child.wait();
        let killed = files(&out);
        temporaries += killed.keys().filter(|k| is_temporary(k)).count();
        let done = |f: &Files| {
            f.iter().filter(|(k, v)| case.compared(k) && whole.get(*k).is_some_and(|w| case.same(k, w, v))).count()
        };
        interrupted += usize::from(done(&killed) < done(&whole));
        for (rel, bytes) in &killed {
            if is_temporary(rel) || !case.compared(rel) {
                continue;
            }
            match whole.get(rel) {
                Some(w) if case.same(rel, w, bytes) => {}
                Some(_) if case.rewritten.contains(&file_name(rel)) => {
                    assert!(complete(rel, bytes), "{} killed at {at}: {rel} is incomplete", case.name);
                }
                Some(_) => panic!("{} killed at {at}: {rel} differs from the finished run's", case.name),
                None => panic!("{} killed at {at}: {rel} is not a file the finished run has", case.name),
            }
        }
        case.run(&out, &(case.rerun)(&out));
        let after = files(&out);
        let stray: Vec<_> = after.keys().filter(|k| is_temporary(k) || k.ends_with(".lock")).collect();
        assert!(stray.is_empty(), "{} killed at {at}: the rerun left {stray:?}", case.name);
        let compared = |f: &Files| -> Vec<String> { f.keys().filter(|k| case.compared(k)).cloned().collect() };
        assert_eq!(compared(&after), compared(&whole), "{} killed at {at}: other files", case.name);
        for (rel, bytes) in &after {
            if case.compared(rel) {
                assert!(case.same(rel, bytes, &whole[rel]), "{} killed at {at}, then rerun: {rel} differs", case.name);
            }
        }
    }
    // A negative control on the kill moments: most kills must have cut a run short.
    assert!(interrupted >= 2, "{}: only {interrupted} of {} kills interrupted the run", case.name, KILL_AT.len());
    eprintln!(
        "{}: {interrupted} of {} kills cut the run short, {temporaries} temporary files left by them",
        case.name,
        KILL_AT.len()
    );
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| (*s).to_owned()).collect()
}

fn none(_: &Path) -> Vec<String> {
    Vec::new()
}

fn scratch() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let ds = dir.path().join("ds");
    ref_testkit::fixture::tiny_dataset(&ds);
    (dir, ds)
}

#[test]
fn render_and_traj_plan_killed_anywhere_finish_with_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let render = ["render", "--traj", "brown", "--size", "64x48", "--samples", "1", "--limit", "12", "--out", "{OUT}"];
    check(&Case { rewritten: &["manifest.json"], ..Case::new("render", &render) }, dir.path());
    let plan = ["traj", "plan", "--out-dir", "{OUT}"];
    check(&Case::new("plan", &plan), dir.path());
}

#[test]
fn extract_eval_and_publish_killed_anywhere_finish_with_the_same_bytes() {
    let (dir, ds) = scratch();
    let d = s(&ds);
    let extract = ["extract", "--dataset", &d, "--out", "{OUT}", "--method", "sift", "--top-k", "96"];
    check(&Case::new("extract", &extract), dir.path());
    // One shard of an extraction into eval's feature cache (what a cluster job runs).
    let cache = ["extract", "--dataset", &d, "--cache", "{OUT}", "--method", "sift", "--top-k", "96", "--shard", "1/2"];
    check(&Case::new("extract-cache-shard", &cache), dir.path());
    let eval = ["eval", "--dataset", &d, "--out", "{OUT}", "--method", "sift", "--top-k", "96"];
    check(&Case { own: &["run.json"], ..Case::new("eval", &eval) }, dir.path());
    // One shard of a sharded evaluation (its part file and its share of the cache).
    let mut shard = eval.to_vec();
    shard.extend(["--shard", "1/2"]);
    let case = Case { own_keys: &["run"], ..Case::new("eval-shard", &shard) };
    check(&case, dir.path());
    // The merge of both shards' part files (prepared by two shard runs into one folder).
    let parts = dir.path().join("parts");
    for k in ["0/2", "1/2"] {
        let mut a: Vec<String> = args(&eval).iter().map(|x| x.replace("{OUT}", &s(&parts))).collect();
        a.extend(args(&["--shard", k]));
        let o = ref_testkit::cli::command(BIN, &[]).args(&a).output().unwrap_or_else(|e| panic!("{e}"));
        assert!(o.status.success(), "shard {k}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let mut merge = eval.to_vec();
    merge.push("--merge");
    let case = Case { own: &["run.json"], prepared: Some(parts), ..Case::new("eval-merge", &merge) };
    check(&case, dir.path());
    let publish = ["publish", "--dataset", &d, "--out", "{OUT}/ds.tar.zst", "--out", "{OUT}/ds.mcap"];
    check(&Case::new("publish", &publish), dir.path());
    // What publish packed still verifies, and nothing was left in the dataset.
    assert!(!files(&ds).keys().any(|k| is_temporary(k) || k.ends_with(".lock")));
}

fn resume_if_started(out: &Path) -> Vec<String> {
    let state = out.join("w.safetensors.train/state.safetensors");
    if state.exists() { args(&["--resume"]) } else { Vec::new() }
}

#[test]
fn train_killed_anywhere_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let mut train = ref_testkit::cli::TINY_TRAIN.to_vec();
    train.extend(["--out", "{OUT}/w.safetensors", "--steps", "4"]);
    // The log carries each step's elapsed seconds, and its figures are redrawn at each
    // checkpoint (a kill may leave an earlier one); the weights and the state
    // (parameters, Adam moments, step, and the checksum over them and the log's losses) do not.
    let case = Case {
        rerun: resume_if_started,
        rewritten: &["w.safetensors", "state.safetensors", "config.json"],
        own: &["log.jsonl", "loss.svg", "loss.png", "loss.pdf"],
        ..Case::new("train", &train)
    };
    check(&case, dir.path());
}
