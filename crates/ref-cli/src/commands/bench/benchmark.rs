//! `ref-dataset bench benchmark`: the README's main job and the evaluation, from nothing, timed
//! stage by stage. It runs this same binary as child processes, exactly the commands a user
//! runs (`render --traj brown --cams 8`, `render --traj yellow --cams 1`, then one
//! `eval --method M` per method, all methods sharing one fresh feature cache as
//! `eval --method a,b,...` does), and prints a table of each stage's wall and CPU time; each
//! evaluation is split into extraction and matching as `eval` measures them. The report goes
//! to `<out>/benchmark.json`.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context as _, bail};
use clap::Args;
use serde::Serialize;

use crate::exit::usage;

#[derive(Debug, Args)]
pub struct BenchmarkArgs {
    /// Work folder: the dataset goes to `<OUT>/dataset`, results and the feature cache to
    /// `<OUT>/results`, the report to `<OUT>/benchmark.json`. It must be new or empty (the
    /// timings are of a fresh run), unless --force.
    #[arg(long, default_value = "datasets/bench-benchmark")]
    pub out: PathBuf,
    /// Methods, one `eval` each, in this order (presets or method files, as `eval --method`).
    #[arg(long, value_delimiter = ',', default_value = "ref,rord,ensemble,sift")]
    pub method: Vec<String>,
    /// Evaluate only the first N queries (a short run, not the benchmark; every image is
    /// still rendered and extracted).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_queries: Option<usize>,
    /// Image size WIDTHxHEIGHT [default: render's, 640x480].
    #[arg(long)]
    pub size: Option<String>,
    /// Flight conditions (a preset or file) [default: render's].
    #[arg(long)]
    pub conditions: Option<String>,
    /// The networks' convolution arithmetic, passed to every `eval` (`eval --precision`).
    #[arg(long, value_enum, default_value_t = crate::args::PrecisionArg::Fp32)]
    pub precision: crate::args::PrecisionArg,
    /// Remove what an earlier run left in --out (its `dataset/`, `results/` and report) first.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One timed stage.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stage {
    /// `render brown`, `eval sift`, or a part of an evaluation: `  extract sift`.
    pub name: String,
    /// Wall time, seconds.
    pub wall_s: f64,
    /// CPU time (user + system) of the stage's process, seconds; `None` for the parts of an
    /// evaluation (one process) and where the system does not say.
    pub cpu_s: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Report {
    format: &'static str,
    tool: String,
    machine: Machine,
    command: Vec<String>,
    methods: Vec<String>,
    max_queries: Option<usize>,
    stages: Vec<Stage>,
    /// Mean Recall@1 per method (percent), as `eval` reports it, so a faster run can be seen
    /// to score the same.
    mean_recall_at_1: Vec<(String, Option<f64>)>,
    total_wall_s: f64,
    total_cpu_s: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Machine {
    cpu: String,
    threads: usize,
    memory_gib: Option<f64>,
}

const FORMAT: &str = "ref-bench-benchmark/1";

pub fn run(a: &BenchmarkArgs) -> anyhow::Result<()> {
    // A method that cannot be built (an empty name included) is refused before minutes of
    // rendering.
    for m in &a.method {
        ref_methods::parse_method(m).map_err(|e| crate::exit::usage_error(format!("--method {m}: {e}")))?;
    }
    prepare(&a.out, a.force)?;
    let exe = std::env::current_exe().context("cannot find this program to run its stages")?;
    let dataset = a.out.join("dataset");
    let results = a.out.join("results");
    let ds = dataset.to_string_lossy().into_owned();
    let mut common: Vec<String> = Vec::new();
    if let Some(s) = &a.size {
        common.extend(["--size".into(), s.clone()]);
    }
    if let Some(c) = &a.conditions {
        common.extend(["--conditions".into(), c.clone()]);
    }
    let t0 = Instant::now();
    let cpu0 = children_cpu_s();
    let mut stages = Vec::new();
    let mut recall = Vec::new();
    for (traj, cams) in [("brown", "8"), ("yellow", "1")] {
        let mut args: Vec<String> = ["render", "--traj", traj, "--cams", cams, "--out", &ds].map(String::from).to_vec();
        args.extend(common.iter().cloned());
        let (stage, _) = timed(&exe, &format!("render {traj}"), &args)?;
        stages.push(stage);
    }
    let res = results.to_string_lossy().into_owned();
    for m in &a.method {
        let mut args: Vec<String> =
            ["eval", "--dataset", &ds, "--out", &res, "--method", m, "--json"].map(String::from).to_vec();
        if let Some(n) = a.max_queries {
            args.extend(["--max-queries".into(), n.to_string()]);
        }
        if a.precision == crate::args::PrecisionArg::Bf16 {
            args.extend(["--precision".into(), "bf16".into()]);
        }
        let (stage, stdout) = timed(&exe, &format!("eval {m}"), &args)?;
        let summary: serde_json::Value = serde_json::from_str(&stdout)
            .with_context(|| format!("stage `eval {m}`: its --json summary is not JSON"))?;
        stages.push(stage);
        for s in summary["methods"].as_array().into_iter().flatten() {
            let name = s["method"].as_str().unwrap_or(m).to_owned();
            for (part, key) in [("extract", "extract_s"), ("match", "score_s")] {
                if let Some(t) = s[key].as_f64() {
                    stages.push(Stage { name: format!("  {part} {name}"), wall_s: t, cpu_s: None });
                }
            }
            let mean = s["rows"]
                .as_array()
                .into_iter()
                .flatten()
                .find(|r| r["label"] == "mean" || r["label"] == "pooled")
                .and_then(|r| r["recall_at"]["1"].as_f64());
            recall.push((name, mean));
        }
    }
    let total_wall_s = t0.elapsed().as_secs_f64();
    let total_cpu_s = cpu_since(cpu0);
    let report = Report {
        format: FORMAT,
        tool: ref_dataset_format::tool(),
        machine: machine(),
        command: std::env::args().collect(),
        methods: a.method.clone(),
        max_queries: a.max_queries,
        stages,
        mean_recall_at_1: recall,
        total_wall_s,
        total_cpu_s,
    };
    let path = a.out.join("benchmark.json");
    let json = serde_json::to_string_pretty(&report)?;
    ref_dataset_format::write_atomic(&path, format!("{json}\n").as_bytes())?;
    if a.json {
        println!("{json}");
    } else {
        print!("{}", table(&report));
        println!("report: {}", path.display());
    }
    Ok(())
}

/// Makes `out` an empty work folder: new, empty, or (with `force`) emptied of what a run writes.
fn prepare(out: &Path, force: bool) -> anyhow::Result<()> {
    let ours = ["dataset", "results", "benchmark.json"];
    if out.exists() {
        if !out.is_dir() {
            usage!("--out {}: not a folder", out.display());
        }
        let entries: Vec<String> = std::fs::read_dir(out)
            .with_context(|| format!("{}: cannot list it", out.display()))?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        if !entries.is_empty() {
            if !force {
                usage!(
                    "--out {}: not empty (the timings are of a fresh run); give --force to remove an earlier run's {}",
                    out.display(),
                    ours.join(", ")
                );
            }
            if let Some(other) = entries.iter().find(|e| !ours.contains(&e.as_str())) {
                usage!("--out {}: holds `{other}`, which no benchmark run writes; give an empty folder", out.display());
            }
            for e in &entries {
                let p = out.join(e);
                let removed = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
                removed.with_context(|| format!("{}: cannot remove it", p.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create it", out.display()))?;
    Ok(())
}

/// Runs this binary with `args` as stage `name`: its progress shows on the terminal (stderr is
/// shared), its standard output is returned. A failing stage fails the benchmark with its exit
/// status and last error line.
fn timed(exe: &Path, name: &str, args: &[String]) -> anyhow::Result<(Stage, String)> {
    let cpu0 = children_cpu_s();
    let t = Instant::now();
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("stage `{name}`: cannot start {}", exe.display()))?;
    let mut stdout = String::new();
    if let Some(mut s) = child.stdout.take() {
        s.read_to_string(&mut stdout).with_context(|| format!("stage `{name}`: cannot read its output"))?;
    }
    let status = child.wait().with_context(|| format!("stage `{name}`: lost its process"))?;
    let wall_s = t.elapsed().as_secs_f64();
    if !status.success() {
        let code = status.code().map_or("a signal".to_owned(), |c| format!("exit {c}"));
        bail!("stage `{name}` failed ({code}; its error is above): ref-dataset {}", args.join(" "));
    }
    Ok((Stage { name: name.to_owned(), wall_s, cpu_s: cpu_since(cpu0) }, stdout))
}

/// CPU seconds (user + system) of the waited-for child processes so far (`/proc/self/stat`'s
/// cutime and cstime); `None` where the system has no such file.
fn children_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    parse_children_ticks(&stat).map(|t| t as f64 / rustix::param::clock_ticks_per_second() as f64)
}

/// The children's CPU seconds since `start` (a [`children_cpu_s`] reading).
fn cpu_since(start: Option<f64>) -> Option<f64> {
    Some(children_cpu_s()? - start?)
}

/// cutime + cstime (fields 16 and 17) of a `/proc/<pid>/stat` line.
fn parse_children_ticks(stat: &str) -> Option<u64> {
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    Some(f.get(13)?.parse::<u64>().ok()? + f.get(14)?.parse::<u64>().ok()?)
}

fn machine() -> Machine {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let cpu = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or_else(|| std::env::consts::ARCH.to_owned(), |s| s.trim().to_owned());
    let memory_gib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        let kb: f64 = m.lines().find(|l| l.starts_with("MemTotal:"))?.split_whitespace().nth(1)?.parse().ok()?;
        Some((kb / (1024.0 * 1024.0) * 10.0).round() / 10.0)
    });
    Machine { cpu, threads: rayon::current_num_threads(), memory_gib }
}

/// The text table: one row per stage, the evaluations' parts indented under them.
fn table(r: &Report) -> String {
    let mut s = format!(
        "{} on {} ({} threads{})\n",
        r.tool,
        r.machine.cpu,
        r.machine.threads,
        r.machine.memory_gib.map_or(String::new(), |g| format!(", {g} GiB"))
    );
    s.push_str(&format!("{:<28} {:>10} {:>10} {:>7}\n", "stage", "wall s", "CPU s", "share"));
    let secs = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.1}"));
    for st in &r.stages {
        let share = 100.0 * st.wall_s / r.total_wall_s.max(1e-9);
        s.push_str(&format!("{:<28} {:>10.1} {:>10} {:>6.1}%\n", st.name, st.wall_s, secs(st.cpu_s), share));
    }
    s.push_str(&format!(
        "{:<28} {:>10.1} {:>10} ({:.1} min)\n",
        "total",
        r.total_wall_s,
        secs(r.total_cpu_s),
        r.total_wall_s / 60.0
    ));
    for (m, v) in &r.mean_recall_at_1 {
        s.push_str(&format!("mean Recall@1 {m}: {}\n", v.map_or("-".to_owned(), |v| format!("{v:.2} %"))));
    }
    if let Some(n) = r.max_queries {
        s.push_str(&format!("(--max-queries {n}: a short run, not the benchmark)\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn children_ticks_are_read_past_a_command_name_with_spaces() {
        // Fields 3.. of `/proc/self/stat`; cutime = 7, cstime = 5.
        let line = "123 (ref dataset) S 1 2 3 4 5 6 7 8 9 10 11 12 7 5 20 0 1 0 100";
        assert_eq!(parse_children_ticks(line), Some(12));
        assert_eq!(parse_children_ticks("123 (x) S 1 2"), None);
        assert!(children_cpu_s().is_some_and(|c| c >= 0.0), "Linux has /proc/self/stat");
    }
}
