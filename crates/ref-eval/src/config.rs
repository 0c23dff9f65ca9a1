//! Settings of the benchmark; every field is written into the results.

use ref_match::{MatchConfig, RansacConfig};

/// How reference candidates are grouped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Protocol {
    /// The paper's: for yaw angle `a`, a query is matched against the references of the camera
    /// yawed by `a` only (20 queries x 8 angles = 160 retrievals).
    #[default]
    PerAngle,
    /// Every reference camera pooled into one candidate set per query.
    Pooled,
}

/// Benchmark settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Reference camera yaws to evaluate, degrees (each must be a camera of the reference rig).
    pub angles_deg: Vec<f64>,
    pub protocol: Protocol,
    /// A retrieval is correct when the retrieved reference's image_index is within this many
    /// of the query's.
    pub index_tolerance: u32,
    /// Recall@N for these N.
    pub recall_at: Vec<usize>,
    /// Recall by geometric overlap: the top-1 reference is correct when it shows at least this
    /// fraction of the query (ground truth `overlap`).
    pub overlap_thresholds: Vec<f32>,
    /// Recall within ground distances, metres: a query counts at N when one of its N best
    /// candidates' camera centres is within the distance of the query camera's centre,
    /// measured on the ground (x and z of the Y-up world).
    pub distance_thresholds_m: Vec<f64>,
    /// Resamples of the bootstrap over queries that gives the `mean` row's 95 % intervals.
    pub bootstrap_resamples: usize,
    /// Seed of that bootstrap (SplitMix64), so the intervals are the same on every run.
    pub bootstrap_seed: u64,
    /// Matching.
    pub matching: MatchConfig,
    /// Geometric verification.
    pub ransac: RansacConfig,
    /// Ensemble: fraction of the pooled matches (most similar first) kept.
    pub ensemble_keep_fraction: f64,
    /// Query and reference trajectories (default: the dataset's query trajectory and the one
    /// it is indexed from).
    pub query: Option<String>,
    pub reference: Option<String>,
    /// Evaluate only the first N queries (quick runs).
    pub max_queries: Option<usize>,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            angles_deg: vec![0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 180.0],
            protocol: Protocol::PerAngle,
            index_tolerance: 2,
            recall_at: vec![1, 5, 10],
            overlap_thresholds: vec![0.1, 0.25, 0.5],
            distance_thresholds_m: vec![10.0, 25.0],
            bootstrap_resamples: 2000,
            bootstrap_seed: 0,
            matching: MatchConfig::default(),
            ransac: RansacConfig::default(),
            ensemble_keep_fraction: 0.5,
            query: None,
            reference: None,
            max_queries: None,
        }
    }
}

impl EvalConfig {
    pub fn validate(&self) -> Result<(), crate::EvalError> {
        let bad = |m: String| Err(crate::EvalError::Config(m));
        if self.angles_deg.is_empty() {
            return bad("no angles to evaluate".into());
        }
        if let Some(d) =
            self.angles_deg.iter().enumerate().find_map(|(i, x)| self.angles_deg[..i].contains(x).then_some(x))
        {
            return bad(format!("angles_deg: {d} is given twice"));
        }
        if self.recall_at.is_empty() || self.recall_at.contains(&0) {
            return bad(format!("recall_at must list N >= 1, got {:?}", self.recall_at));
        }
        if self.distance_thresholds_m.iter().any(|t| !(t.is_finite() && *t >= 0.0)) {
            return bad(format!(
                "distance_thresholds_m must be finite distances >= 0 m, got {:?}",
                self.distance_thresholds_m
            ));
        }
        if self.bootstrap_resamples < 100 {
            return bad(format!("bootstrap_resamples must be at least 100, got {}", self.bootstrap_resamples));
        }
        if !(0.0..=1.0).contains(&self.ensemble_keep_fraction) {
            return bad(format!("ensemble_keep_fraction must be in [0, 1], got {}", self.ensemble_keep_fraction));
        }
        self.matching.validate()?;
        self.ransac.validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_settings_default_and_are_checked() {
        // A configuration written before distances and intervals existed.
        let old: EvalConfig =
            serde_json::from_str(r#"{"angles_deg": [0.0], "recall_at": [1, 5]}"#).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(old.distance_thresholds_m, vec![10.0, 25.0]);
        assert_eq!((old.bootstrap_resamples, old.bootstrap_seed), (2000, 0));
        assert!(old.validate().is_ok());
        let msg = |c: EvalConfig| c.validate().err().map(|e| e.to_string()).unwrap_or_default();
        let e = msg(EvalConfig { angles_deg: vec![0.0, 45.0, 0.0], ..EvalConfig::default() });
        assert!(e.contains("angles_deg: 0 is given twice"), "{e}");
        let e = msg(EvalConfig { distance_thresholds_m: vec![10.0, f64::NAN], ..EvalConfig::default() });
        assert!(e.contains("distance_thresholds_m"), "{e}");
        let e = msg(EvalConfig { distance_thresholds_m: vec![-1.0], ..EvalConfig::default() });
        assert!(e.contains("distance_thresholds_m"), "{e}");
        let e = msg(EvalConfig { bootstrap_resamples: 10, ..EvalConfig::default() });
        assert!(e.contains("bootstrap_resamples"), "{e}");
    }
}
