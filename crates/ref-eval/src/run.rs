//! Scoring every query against every candidate and ranking the candidates.

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;
use ref_features::{FeatureExtractor, Features};

use crate::cache::{CacheStats, FeatureCache};
use crate::metrics::{RecallRow, Retrieval, mean_row, rank, recall_row, retrieval};
use crate::prior::RotationPrior;
use crate::protocol::{Benchmark, Image, Query};
use crate::score::{PairResult, score_matches, score_pair};
use crate::source::{FeatureStore, MatchStore};
use crate::{EvalConfig, EvalError, Progress, Protocol};

/// A method: one extractor, or several whose matches are pooled (the ensemble), or stored
/// features (and matches) read from files instead of extractors.
pub struct MethodSpec<'a> {
    /// Name of the results folder.
    pub name: String,
    /// The full name tables and `recall.json` carry (`ensemble(ref+rord-style)`).
    pub label: String,
    pub extractors: Vec<&'a dyn FeatureExtractor>,
    /// Stored features used instead of `extractors` (which are then empty), scored with MNN
    /// and RANSAC, or with `matches` when given.
    pub store: Option<&'a dyn FeatureStore>,
    /// Stored matches of every pair, verified by RANSAC instead of MNN (with `store`).
    pub matches: Option<&'a dyn MatchStore>,
    /// The method's resolved configuration, recorded in `recall.json`.
    pub config: Option<serde_json::Value>,
    /// Rotation-prior matching ([`crate::prior`]): the query's orientation channels are
    /// shifted by each candidate set's yaw before matching (per-angle protocol only).
    pub rotation_prior: Option<RotationPrior>,
}

impl<'a> MethodSpec<'a> {
    /// A method named `name` (folder and label alike) with no recorded configuration.
    pub fn new(name: impl Into<String>, extractors: Vec<&'a dyn FeatureExtractor>) -> MethodSpec<'a> {
        let name = name.into();
        MethodSpec {
            label: name.clone(),
            name,
            extractors,
            store: None,
            matches: None,
            config: None,
            rotation_prior: None,
        }
    }

    /// A method of stored features (and matches) named `name` (the results folder) and
    /// `label`, recording what it reads as its configuration.
    pub fn stored(
        name: impl Into<String>,
        label: impl Into<String>,
        store: &'a dyn FeatureStore,
        matches: Option<&'a dyn MatchStore>,
        cfg: &EvalConfig,
    ) -> MethodSpec<'a> {
        let mut config = serde_json::json!({ "features": store.describe(), "verification": cfg.ransac });
        match matches {
            Some(m) => config["matches"] = m.describe(),
            None => config["matching"] = serde_json::to_value(cfg.matching).unwrap_or_default(),
        }
        MethodSpec {
            name: name.into(),
            label: label.into(),
            extractors: Vec::new(),
            store: Some(store),
            matches,
            config: Some(config),
            rotation_prior: None,
        }
    }

    /// The features of `image` for each of the method's extractors (or its store): from the
    /// store, or from the cache (extracted when missing).
    pub(crate) fn features(
        &self,
        cache: &FeatureCache,
        bench: &Benchmark,
        image: &Image,
    ) -> Result<Vec<Features>, EvalError> {
        if let Some(s) = self.store {
            return Ok(vec![s.features(&image.path)?]);
        }
        self.extractors.iter().map(|e| cache.load_or_extract(*e, &bench.root, image).map(|f| f.0)).collect()
    }

    /// The query features to match against the candidates at `yaw_deg`: shifted by the
    /// rotation prior when the method has one, else `query` itself.
    pub fn query_features<'f>(
        &self,
        query: &'f [Features],
        yaw_deg: Option<f64>,
    ) -> Result<std::borrow::Cow<'f, [Features]>, EvalError> {
        let Some(p) = self.rotation_prior else {
            return Ok(std::borrow::Cow::Borrowed(query));
        };
        let Some(yaw) = yaw_deg else {
            return Err(EvalError::Config(format!(
                "method {}: the rotation prior needs the per-angle protocol (a known yaw per candidate set)",
                self.name
            )));
        };
        let s = p.shift_for(yaw);
        Ok(std::borrow::Cow::Owned(query.iter().map(|f| p.shifted(f, s)).collect::<Result<Vec<_>, _>>()?))
    }

    /// Scores one pair: the stored matches when the method has them, else MNN (or the
    /// ensemble) on `parts`, then RANSAC.
    pub(crate) fn score(
        &self,
        parts: &[(&Features, &Features)],
        query: &str,
        reference: &str,
        cfg: &EvalConfig,
        keep_details: bool,
    ) -> Result<PairResult, EvalError> {
        match (self.matches, parts) {
            (Some(m), [(q, r)]) => {
                let matches = m.matches(query, reference, q.len(), r.len())?;
                score_matches(q, r, &matches, cfg, keep_details)
            }
            (Some(_), _) => {
                Err(EvalError::Config(format!("method {}: stored matches need one feature set", self.name)))
            }
            (None, _) => score_pair(parts, cfg, keep_details),
        }
    }

    /// How many feature sets each image has (extractors, or the one store).
    fn parts(&self) -> usize {
        if self.store.is_some() { 1 } else { self.extractors.len() }
    }
}

impl std::fmt::Debug for MethodSpec<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut m: Vec<&str> = self.extractors.iter().map(|e| e.method()).collect();
        m.extend(self.store.map(|s| s.method()));
        m.extend(self.matches.map(|s| s.method()));
        write!(f, "MethodSpec({}: {m:?})", self.name)
    }
}

/// An extractor as recorded in the results.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExtractorRecord {
    pub method: String,
    pub fingerprint: String,
}

/// The results of one method on one dataset (`recall.json`). Deterministic: the same
/// dataset, features and settings give the same bytes; timings are kept apart in [`RunInfo`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalResult {
    pub format: String,
    /// The method's full name.
    pub method: String,
    /// Its resolved configuration (extractors, weights, matcher, verifier), when recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method_config: Option<serde_json::Value>,
    pub dataset: String,
    pub query_trajectory: String,
    pub reference_trajectory: String,
    pub extractors: Vec<ExtractorRecord>,
    pub config: EvalConfig,
    /// One row per angle, then `mean` (per-angle protocol), or one `pooled` row.
    pub rows: Vec<RecallRow>,
    pub retrievals: Vec<Retrieval>,
    pub pairs_scored: usize,
}

/// How the run went (`run.json`; not deterministic).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunInfo {
    pub tool: String,
    pub threads: usize,
    pub cache: Vec<CacheStats>,
    pub extract_s: f64,
    pub score_s: f64,
    pub pairs_per_s: f64,
    /// Shards merged into this result (absent for an unsharded run): their cache statistics
    /// and timings are summed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shards: Option<u32>,
}

/// Features of a list of images for every extractor (or the store): `[extractor][image]`.
fn load_all(
    cache: &FeatureCache,
    spec: &MethodSpec<'_>,
    bench: &Benchmark,
    images: &[&Image],
) -> Result<Vec<Vec<Features>>, EvalError> {
    if let Some(s) = spec.store {
        return Ok(vec![images.par_iter().map(|img| s.features(&img.path)).collect::<Result<Vec<_>, _>>()?]);
    }
    spec.extractors
        .iter()
        .map(|e| {
            images
                .par_iter()
                .map(|img| cache.load_or_extract(*e, &bench.root, img).map(|f| f.0))
                .collect::<Result<Vec<_>, _>>()
        })
        .collect()
}

fn overlap(q: &Query, camera: &str, index: u32) -> f32 {
    q.truth.overlap.get(camera).and_then(|l| l.iter().find(|(i, _)| *i == index)).map_or(0.0, |(_, f)| *f)
}

/// The ground distance from the query's camera to a candidate's, looked up among `refs`.
fn ground_distance(q: &Query, refs: &HashMap<(&str, u32), &Image>, camera: &str, index: u32) -> Option<f64> {
    refs.get(&(camera, index)).map(|r| q.image.ground_distance_m(r))
}

/// References by `(camera, image_index)`, as candidates name them.
fn by_name<'a>(refs: &[&'a Image]) -> HashMap<(&'a str, u32), &'a Image> {
    refs.iter().map(|r| ((r.camera.as_str(), r.image_index), *r)).collect()
}

/// Candidates of one query, ranked: `(camera, image_index, inliers)`.
type Ranked = Vec<(String, u32, u32)>;

/// Scores `queries x references` and returns each query's ranked candidates.
fn rank_all(
    spec: &MethodSpec<'_>,
    queries: &[&Image],
    qf: &[Vec<Features>],
    refs: &[&Image],
    rf: &[Vec<Features>],
    cfg: &EvalConfig,
    progress: &dyn Progress,
) -> Result<Vec<Ranked>, EvalError> {
    let nq = qf[0].len();
    let pairs: Vec<(usize, usize)> = (0..nq).flat_map(|q| (0..refs.len()).map(move |r| (q, r))).collect();
    let scores: Vec<u32> = pairs
        .par_iter()
        .map(|&(q, r)| {
            let parts: Vec<(&Features, &Features)> = (0..spec.parts()).map(|e| (&qf[e][q], &rf[e][r])).collect();
            let s = spec.score(&parts, &queries[q].path, &refs[r].path, cfg, false).map(|p| p.inliers);
            progress.inc(1);
            s
        })
        .collect::<Result<_, _>>()?;
    Ok((0..nq)
        .map(|q| {
            let mut c: Vec<(String, u32, u32)> = refs
                .iter()
                .enumerate()
                .map(|(r, img)| (img.camera.clone(), img.image_index, scores[q * refs.len() + r]))
                .collect();
            rank(&mut c);
            c
        })
        .collect())
}

/// Runs the benchmark for one method. `jobs` bounds the threads used for extraction and
/// matching.
pub fn evaluate(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cache: &FeatureCache,
    cfg: &EvalConfig,
    jobs: usize,
    progress: &dyn Progress,
) -> Result<(EvalResult, RunInfo), EvalError> {
    let queries: Vec<&Query> = bench.queries.iter().collect();
    let (retrievals, pairs, info) = score_queries(bench, spec, cache, cfg, jobs, progress, &queries)?;
    Ok((assemble(bench, spec, cfg, retrievals, pairs), info))
}

/// A thread pool of `jobs` threads.
fn pool_of(jobs: usize) -> Result<rayon::ThreadPool, EvalError> {
    rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build().map_err(|e| EvalError::Config(e.to_string()))
}

/// Extracts what `queries` need (their images and every reference) and scores them against
/// every candidate: their retrievals (angle by angle, queries in the order given, in the
/// per-angle protocol), the pairs scored, and the timings.
pub(crate) fn score_queries(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cache: &FeatureCache,
    cfg: &EvalConfig,
    jobs: usize,
    progress: &dyn Progress,
    queries: &[&Query],
) -> Result<(Vec<Retrieval>, usize, RunInfo), EvalError> {
    cfg.validate()?;
    if spec.extractors.is_empty() && spec.store.is_none() {
        return Err(EvalError::Config(format!("method {} has no extractor", spec.name)));
    }
    if spec.matches.is_some() && spec.store.is_none() {
        return Err(EvalError::Config(format!("method {}: stored matches need stored features", spec.name)));
    }
    let pool = pool_of(jobs)?;
    let mut info = RunInfo { tool: ref_dataset_format::tool(), threads: jobs.max(1), ..RunInfo::default() };
    let t0 = Instant::now();
    let mut images: Vec<&Image> = queries.iter().map(|q| &q.image).collect();
    for a in &bench.angles {
        images.extend(a.references.iter());
    }
    let mut seen = std::collections::HashSet::new();
    images.retain(|i| seen.insert(i.path.clone()));
    for e in &spec.extractors {
        info.cache.push(cache.ensure(*e, &bench.root, &images, jobs, progress)?);
    }
    if let Some(store) = spec.store {
        // Every image and pair is looked up before anything is scored.
        let names: Vec<&str> = images.iter().map(|i| i.path.as_str()).collect();
        let pairs: Vec<(&str, &str)> = match spec.matches {
            None => Vec::new(),
            Some(_) => {
                // Both protocols score each query against every reference of every angle.
                let refs: Vec<&Image> = bench.angles.iter().flat_map(|a| &a.references).collect();
                queries
                    .iter()
                    .flat_map(|q| refs.iter().map(move |r| (q.image.path.as_str(), r.path.as_str())))
                    .collect()
            }
        };
        crate::source::check(store, spec.matches, &names, &pairs)?;
    }
    info.extract_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let query_images: Vec<&Image> = queries.iter().map(|q| &q.image).collect();
    let (retrievals, pairs) = pool.install(|| -> Result<(Vec<Retrieval>, usize), EvalError> {
        let qf = load_all(cache, spec, bench, &query_images)?;
        let mut out = Vec::new();
        let mut pairs = 0;
        let sets: Vec<(Option<f64>, Vec<&Image>)> = match cfg.protocol {
            Protocol::PerAngle => {
                bench.angles.iter().map(|a| (Some(a.yaw_deg), a.references.iter().collect())).collect()
            }
            Protocol::Pooled => vec![(None, bench.angles.iter().flat_map(|a| a.references.iter()).collect())],
        };
        let total: usize = sets.iter().map(|(_, refs)| refs.len() * queries.len()).sum();
        progress.start(&format!("match {}", spec.name), total as u64);
        for (yaw, refs) in &sets {
            let rf = load_all(cache, spec, bench, refs)?;
            let ranked = if queries.is_empty() {
                Vec::new()
            } else {
                let shifted: Vec<Vec<Features>>;
                let qf = match spec.rotation_prior {
                    None => &qf,
                    Some(_) => {
                        shifted = qf
                            .iter()
                            .map(|per| spec.query_features(per, *yaw).map(|c| c.into_owned()))
                            .collect::<Result<_, _>>()?;
                        &shifted
                    }
                };
                rank_all(spec, &query_images, qf, refs, &rf, cfg, progress)?
            };
            pairs += refs.len() * queries.len();
            let named = by_name(refs);
            for (q, c) in queries.iter().zip(&ranked) {
                out.push(retrieval(
                    q.image.image_index,
                    *yaw,
                    c,
                    cfg,
                    |cam, i| overlap(q, cam, i),
                    |cam, i| ground_distance(q, &named, cam, i),
                ));
            }
        }
        progress.finish();
        Ok((out, pairs))
    })?;
    info.score_s = t1.elapsed().as_secs_f64();
    info.pairs_per_s = pairs as f64 / info.score_s.max(1e-9);
    Ok((retrievals, pairs, info))
}

/// The result of a method from every query's retrievals (in [`score_queries`]'s order for
/// all of the benchmark's queries).
pub(crate) fn assemble(
    bench: &Benchmark,
    spec: &MethodSpec<'_>,
    cfg: &EvalConfig,
    retrievals: Vec<Retrieval>,
    pairs: usize,
) -> EvalResult {
    let mut rows = Vec::new();
    match cfg.protocol {
        Protocol::PerAngle => {
            for a in &bench.angles {
                let g: Vec<&Retrieval> = retrievals.iter().filter(|r| r.yaw_deg == Some(a.yaw_deg)).collect();
                rows.push(recall_row(&format!("{}", a.yaw_deg), &g, cfg));
            }
            rows.push(mean_row(&retrievals.iter().collect::<Vec<_>>(), cfg));
        }
        Protocol::Pooled => rows.push(recall_row("pooled", &retrievals.iter().collect::<Vec<_>>(), cfg)),
    }
    EvalResult {
        format: crate::report::FORMAT.into(),
        method: spec.label.clone(),
        method_config: spec.config.clone(),
        dataset: bench.name.clone(),
        query_trajectory: bench.query_trajectory.clone(),
        reference_trajectory: bench.reference_trajectory.clone(),
        extractors: extractor_records(spec),
        config: cfg.clone(),
        rows,
        retrievals,
        pairs_scored: pairs,
    }
}

/// The extractors of a method as the results record them.
pub(crate) fn extractor_records(spec: &MethodSpec<'_>) -> Vec<ExtractorRecord> {
    let mut out: Vec<ExtractorRecord> = spec
        .extractors
        .iter()
        .map(|e| ExtractorRecord { method: e.method().into(), fingerprint: e.fingerprint() })
        .collect();
    out.extend(spec.store.map(|s| ExtractorRecord { method: s.method().into(), fingerprint: s.fingerprint() }));
    out.extend(spec.matches.map(|m| ExtractorRecord { method: m.method().into(), fingerprint: m.fingerprint() }));
    out
}
