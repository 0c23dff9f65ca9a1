//! Sharded evaluation: shard `I` of `N` scores the queries at positions `k % N == I` of the
//! benchmark's query list against every candidate and writes its retrievals to
//! `<method dir>/shards/part.<I>of<N>.json`; [`merge`] puts the parts back into the result an
//! unsharded run gives, byte for byte (`recall.json`, `recall.csv`, `recall.md`).
//!
//! A pair's score depends on the pair alone (features, matcher and RANSAC seed), so a query
//! scored in a shard has the retrieval it has in a whole run; the merge only restores the
//! order (angle by angle, queries in benchmark order) before the recall rows and their
//! intervals are computed.
//!
//! The merge refuses, naming what is wrong, rather than give a partial table: no parts;
//! parts of different shard counts (a stale run); a missing part; a part whose header names
//! another shard than its file, another method, extractor fingerprint, configuration, dataset
//! or query set; a query missing or present twice.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use ref_dataset_format::Shard;

use crate::cache::{CacheStats, FeatureCache};
use crate::metrics::Retrieval;
use crate::protocol::{Benchmark, Query};
use crate::run::{EvalResult, ExtractorRecord, MethodSpec, RunInfo, assemble, extractor_records, score_queries};
use crate::{EvalConfig, EvalError, Progress};

/// The `format` of a shard's part file.
pub const FORMAT: &str = "ref-eval.shard/1";

/// One shard's part of a method's results.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShardPart {
    pub format: String,
    pub shard: Shard,
    pub method: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method_config: Option<serde_json::Value>,
    pub dataset: String,
    pub query_trajectory: String,
    pub reference_trajectory: String,
    pub extractors: Vec<ExtractorRecord>,
    pub config: EvalConfig,
    /// Queries of the whole benchmark (all shards).
    pub benchmark_queries: usize,
    /// image_index of this shard's queries, in benchmark order.
    pub queries: Vec<u32>,
    pub retrievals: Vec<Retrieval>,
    pub pairs_scored: usize,
    /// How this shard's run went (timings are not deterministic; the merge sums them).
    pub run: RunInfo,
}

/// The folder of a method's parts.
pub fn shards_dir(method_dir: &Path) -> PathBuf {
    method_dir.join("shards")
}

/// The part file of `shard` in a method's folder.
pub fn part_path(method_dir: &Path, shard: Shard) -> PathBuf {
    shards_dir(method_dir).join(format!("part.{}of{}.json", shard.index, shard.count))
}

/// The shard a part file's name gives (`part.1of4.json`), `None` for other names.
fn shard_of_name(name: &str) -> Option<Shard> {
    let (i, n) = name.strip_prefix("part.")?.strip_suffix(".json")?.split_once("of")?;
    if i.is_empty() || n.is_empty() || !i.bytes().chain(n.bytes()).all(|b| b.is_ascii_digit()) {
        return None;
    }
    Shard::parse(&format!("{i}/{n}"))
}

/// This shard's queries, in benchmark order.
fn queries_of(bench: &Benchmark, shard: Shard) -> Vec<&Query> {
    bench.queries.iter().enumerate().filter(|(k, _)| shard.owns(*k)).map(|(_, q)| q).collect()
}

/// Scores shard `shard` of the queries (extracting what it needs: its queries and every
/// reference) and writes its part into `method_dir`; returns the part's path and the part.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_shard(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cache: &FeatureCache,
    cfg: &EvalConfig,
    jobs: usize,
    progress: &dyn Progress,
    shard: Shard,
    method_dir: &Path,
) -> Result<(PathBuf, ShardPart), EvalError> {
    let queries = queries_of(bench, shard);
    let (retrievals, pairs, run) = score_queries(bench, spec, cache, cfg, jobs, progress, &queries)?;
    let part = ShardPart {
        format: FORMAT.into(),
        shard,
        method: spec.label.clone(),
        method_config: spec.config.clone(),
        dataset: bench.name.clone(),
        query_trajectory: bench.query_trajectory.clone(),
        reference_trajectory: bench.reference_trajectory.clone(),
        extractors: extractor_records(spec),
        config: cfg.clone(),
        benchmark_queries: bench.queries.len(),
        queries: queries.iter().map(|q| q.image.image_index).collect(),
        retrievals,
        pairs_scored: pairs,
        run,
    };
    let path = part_path(method_dir, shard);
    let json = serde_json::to_string_pretty(&part).map_err(|e| EvalError::io(&path, e))?;
    ref_dataset_format::write_atomic(&path, json.as_bytes())?;
    Ok((path, part))
}

fn refuse(path: &Path, problem: impl Into<String>) -> EvalError {
    EvalError::Dataset { path: path.to_path_buf(), problem: problem.into() }
}

/// The part files in a method's folder, by shard.
fn list_parts(dir: &Path) -> Result<BTreeMap<Shard, PathBuf>, EvalError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(refuse(dir, "no shard results: run `eval --shard I/N` for every shard first"));
        }
        Err(e) => return Err(EvalError::io(dir, e)),
    };
    let mut parts = BTreeMap::new();
    for entry in entries {
        let entry = entry.map_err(|e| EvalError::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue; // temporary files of writes in progress
        }
        match shard_of_name(&name) {
            Some(s) => {
                parts.insert(s, entry.path());
            }
            None if name.starts_with("part.") => {
                return Err(refuse(&entry.path(), "not a shard part's name (expected part.<I>of<N>.json)"));
            }
            None => {}
        }
    }
    if parts.is_empty() {
        return Err(refuse(dir, "no shard results: run `eval --shard I/N` for every shard first"));
    }
    Ok(parts)
}

/// Merges a method's shard parts (in `method_dir/shards/`) into the result of an unsharded
/// run on `bench` with `spec` and `cfg`, after checking every part belongs to it.
pub fn merge(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cfg: &EvalConfig,
    method_dir: &Path,
) -> Result<(EvalResult, RunInfo), EvalError> {
    let dir = shards_dir(method_dir);
    let parts = list_parts(&dir)?;
    let mut counts: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    for s in parts.keys() {
        counts.entry(s.count).or_default().push(s.to_string());
    }
    if counts.len() > 1 {
        let runs: Vec<String> = counts.iter().map(|(n, s)| format!("{n} shards ({})", s.join(", "))).collect();
        return Err(refuse(
            &dir,
            format!("parts of runs with different shard counts: {}; remove the stale run's parts", runs.join(" and ")),
        ));
    }
    let count = parts.keys().next().map_or(1, |s| s.count);
    let missing: Vec<String> = (0..count)
        .map(|index| Shard { index, count })
        .filter(|s| !parts.contains_key(s))
        .map(|s| s.to_string())
        .collect();
    if !missing.is_empty() {
        let runs: Vec<String> = missing.iter().map(|s| format!("`eval --shard {s}`")).collect();
        return Err(refuse(
            &dir,
            format!(
                "missing shard{} {}: run {} (with the same settings) before merging",
                if missing.len() == 1 { "" } else { "s" },
                missing.join(", "),
                runs.join(", ")
            ),
        ));
    }
    let want = ShardPart {
        format: FORMAT.into(),
        shard: Shard { index: 0, count },
        method: spec.label.clone(),
        method_config: spec.config.clone(),
        dataset: bench.name.clone(),
        query_trajectory: bench.query_trajectory.clone(),
        reference_trajectory: bench.reference_trajectory.clone(),
        extractors: extractor_records(spec),
        config: cfg.clone(),
        benchmark_queries: bench.queries.len(),
        queries: Vec::new(),
        retrievals: Vec::new(),
        pairs_scored: 0,
        run: RunInfo::default(),
    };
    // (query image_index, yaw bits) -> (retrieval, the shard that gave it)
    let mut found: HashMap<(u32, Option<u64>), (Retrieval, Shard)> = HashMap::new();
    let mut pairs = 0;
    let mut run = RunInfo { tool: ref_dataset_format::tool(), shards: Some(count), ..RunInfo::default() };
    for (&shard, path) in &parts {
        let text = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| EvalError::io(path, e))?;
        let part: ShardPart =
            serde_json::from_str(&text).map_err(|e| refuse(path, format!("not a shard part: {e}")))?;
        if part.format != FORMAT {
            return Err(refuse(path, format!("format `{}`, this build reads {FORMAT}", part.format)));
        }
        if part.shard != shard {
            return Err(refuse(path, format!("holds shard {} but is named as shard {shard}", part.shard)));
        }
        let differs = [
            ("method", part.method != want.method),
            ("method configuration", part.method_config != want.method_config),
            ("dataset", part.dataset != want.dataset),
            (
                "trajectories",
                (&part.query_trajectory, &part.reference_trajectory)
                    != (&want.query_trajectory, &want.reference_trajectory),
            ),
            ("extractors (method or fingerprint)", part.extractors != want.extractors),
            ("evaluation settings", part.config != want.config),
            ("number of queries", part.benchmark_queries != want.benchmark_queries),
        ];
        if let Some((what, _)) = differs.iter().find(|(_, d)| *d) {
            return Err(refuse(
                path,
                format!(
                    "shard {shard} was scored with another {what} than this merge's (`{}`); rerun the shard with the \
                     same settings or merge with the shard's",
                    spec.label
                ),
            ));
        }
        let expected: Vec<u32> = queries_of(bench, shard).iter().map(|q| q.image.image_index).collect();
        if part.queries != expected {
            return Err(refuse(
                path,
                format!(
                    "shard {shard} covers queries {:?}, the benchmark's shard {shard} is {expected:?}",
                    part.queries
                ),
            ));
        }
        for r in part.retrievals {
            let key = (r.query_index, r.yaw_deg.map(f64::to_bits));
            if !part.queries.contains(&r.query_index) {
                return Err(refuse(path, format!("holds query {} outside its shard", r.query_index)));
            }
            if let Some((_, other)) = found.get(&key) {
                return Err(refuse(
                    path,
                    format!(
                        "query {}{} is duplicated: shard {other} already has it",
                        r.query_index,
                        r.yaw_deg.map(|y| format!(" at {y} deg")).unwrap_or_default()
                    ),
                ));
            }
            found.insert(key, (r, shard));
        }
        pairs += part.pairs_scored;
        run.threads = run.threads.max(part.run.threads);
        run.extract_s += part.run.extract_s;
        run.score_s += part.run.score_s;
        if run.cache.is_empty() {
            run.cache = vec![CacheStats::default(); part.run.cache.len()];
        }
        for (sum, c) in run.cache.iter_mut().zip(&part.run.cache) {
            sum.reused += c.reused;
            sum.extracted += c.extracted;
            sum.repaired += c.repaired;
        }
    }
    run.pairs_per_s = pairs as f64 / run.score_s.max(1e-9);
    // The order of an unsharded run: candidate set by candidate set, queries in order.
    let sets: Vec<Option<f64>> = match cfg.protocol {
        crate::Protocol::PerAngle => bench.angles.iter().map(|a| Some(a.yaw_deg)).collect(),
        crate::Protocol::Pooled => vec![None],
    };
    let mut retrievals = Vec::with_capacity(found.len());
    for yaw in &sets {
        for q in &bench.queries {
            let key = (q.image.image_index, yaw.map(f64::to_bits));
            let Some((r, _)) = found.remove(&key) else {
                return Err(refuse(
                    &dir,
                    format!(
                        "query {}{} is in no shard's part",
                        q.image.image_index,
                        yaw.map(|y| format!(" at {y} deg")).unwrap_or_default()
                    ),
                ));
            };
            retrievals.push(r);
        }
    }
    if let Some(((q, _), (_, shard))) = found.iter().next() {
        return Err(refuse(&part_path(method_dir, *shard), format!("holds query {q} at an angle the benchmark lacks")));
    }
    Ok((assemble(bench, spec, cfg, retrievals, pairs), run))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn part_names_round_trip_and_strangers_are_not_parts() {
        let s = Shard { index: 2, count: 5 };
        let p = part_path(Path::new("r/sift"), s);
        assert_eq!(p, Path::new("r/sift/shards/part.2of5.json"));
        assert_eq!(shard_of_name("part.2of5.json"), Some(s));
        for bad in ["part.5of5.json", "part.2of.json", "part.of5.json", "part.+2of5.json", "part.2of5.json.tmp", "x"] {
            assert_eq!(shard_of_name(bad), None, "{bad}");
        }
    }
}
