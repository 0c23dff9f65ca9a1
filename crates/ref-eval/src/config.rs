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
        if self.recall_at.is_empty() || self.recall_at.contains(&0) {
            return bad(format!("recall_at must list N >= 1, got {:?}", self.recall_at));
        }
        if !(0.0..=1.0).contains(&self.ensemble_keep_fraction) {
            return bad(format!("ensemble_keep_fraction must be in [0, 1], got {}", self.ensemble_keep_fraction));
        }
        self.matching.validate()?;
        self.ransac.validate()?;
        Ok(())
    }
}
