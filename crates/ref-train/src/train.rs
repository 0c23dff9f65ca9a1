//! The training loop: pairs from [`crate::data`], the network of [`crate::model`], the losses of
//! [`crate::loss`], Adam, periodic checkpoints and a loss log; resumable, and a pure function of
//! the configuration (for a fixed thread count).
//!
//! # Files
//! Training `--out weights/NAME.safetensors` writes, besides that file (the inference
//! checkpoint, rewritten at every checkpoint), a folder `weights/NAME.safetensors.train/`:
//! - `config.json`: the [`TrainConfig`];
//! - `state.safetensors`: parameters, Adam moments and BatchNorm statistics at the last
//!   checkpoint, with the step in its metadata;
//! - `log.jsonl`: one line per step (the losses and the elapsed time).
//!
//! Every file is written to a temporary name and renamed, so an interrupted run leaves the last
//! checkpoint intact, and `resume` continues from it with the same pairs, samples and updates
//! as an uninterrupted run.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use burn::tensor::{Device, Tensor, TensorData};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::data::{AdaptiveRange, DataConfig, Pair, PairSource};
use crate::loss::{LossConfig, r2d2_loss};
use crate::model::{Arch, Model, normalise_into, tensor_values};

/// Everything that decides a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub arch: Arch,
    /// The pairs (the ReF recipe without rotation augmentation, RoRD-style with it).
    pub data: DataConfig,
    /// Seed of the pair stream (the same for both models: the same pairs).
    pub data_seed: u64,
    /// Seed of the initial weights and of the loss's query sampling.
    pub seed: u64,
    /// Pairs per step.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: f64,
    /// L2 weight decay added to the gradient (PyTorch's Adam `weight_decay`).
    pub weight_decay: f64,
    pub loss: LossConfig,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// The checkpoint the weights start from (fine-tuning), instead of a random
    /// initialisation from `seed`; absent in runs from scratch.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<InitFrom>,
}

/// The starting weights of a fine-tuning run: the file and its SHA-256, which a fresh run
/// checks before reading it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitFrom {
    /// As given on the command line.
    pub path: PathBuf,
    /// Hex SHA-256 of the file's bytes.
    pub sha256: String,
}

impl InitFrom {
    /// `path` with its SHA-256 computed now.
    ///
    /// # Errors
    /// The file cannot be read.
    pub fn of(path: &Path) -> Result<InitFrom, TrainError> {
        let (sha256, _) = ref_dataset_format::hash::sha256_file(path)?;
        Ok(InitFrom { path: path.to_path_buf(), sha256 })
    }

    /// `path` with its SHA-256, and the architecture of the network it holds
    /// ([`crate::model::arch_of_checkpoint`]).
    ///
    /// # Errors
    /// The file cannot be read, is not a checkpoint, or holds no network training builds.
    pub fn read(path: &Path) -> Result<(InitFrom, Arch), TrainError> {
        let init = InitFrom::of(path)?;
        let ck = ref_weights::load(path).map_err(|e| TrainError::io(path, e))?;
        Ok((init, crate::model::arch_of_checkpoint(&ck)?))
    }
}

impl TrainConfig {
    /// The project's recipe for `--arch ref|rord-style`: the same pairs, losses, batch and
    /// schedule; only the architecture and the rotation augmentation differ.
    pub fn recipe(arch_name: &str) -> Option<TrainConfig> {
        let arch = Arch::named(arch_name)?;
        let preset = match arch {
            Arch::Ref { .. } => "ref",
            Arch::RordStyle { .. } => "rord",
        };
        let mut data = DataConfig::preset(preset)?;
        // Reduced resolution for a 2-core CPU: 128 x 128 crops, cut from renders of the
        // evaluation's size (640 x 480, the rig's field of view), so that the ground sampling
        // distance and the perspective are the benchmark's (0.3 m per pixel at 120 m).
        data.view.render_width = 640;
        data.view.render_height = 480;
        data.view.crop_width = 128;
        data.view.crop_height = 128;
        let batch = 4;
        let loss = LossConfig::default();
        if data.rotation.enabled {
            // The rotation range widens from 0 while the network keeps its mean AP at R2D2's
            // `base` (see `AdaptiveRange`): at most 0.45 degrees per step, the full circle in
            // 400 steps at the earliest.
            data.rotation.adaptive =
                Some(AdaptiveRange { start_deg: 0.0, step_deg: 0.45, window: 25, min_ap: loss.base });
        }
        Some(TrainConfig {
            arch,
            data,
            data_seed: 1,
            seed: 1,
            batch,
            lr: 5e-4,
            weight_decay: 5e-4,
            loss,
            checkpoint_every: 25,
            init: None,
        })
    }

    pub fn validate(&self) -> Result<(), TrainError> {
        self.data.validate()?;
        if self.batch == 0 {
            return Err(TrainError::config("batch", "must be at least 1"));
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return Err(TrainError::config("lr", "must be positive"));
        }
        if !(self.weight_decay >= 0.0 && self.weight_decay.is_finite()) {
            return Err(TrainError::config("weight_decay", "must be at least 0"));
        }
        if self.checkpoint_every == 0 {
            return Err(TrainError::config("checkpoint_every", "must be at least 1"));
        }
        let (w, h) = (self.data.view.crop_width as i64, self.data.view.crop_height as i64);
        let b = self.loss.sampler.border;
        if w <= 2 * b || h <= 2 * b || (w as usize) < self.loss.patch || (h as usize) < self.loss.patch {
            return Err(TrainError::config(
                "data.view.crop_width",
                format!("crops of {w} x {h} leave no queries inside the {b}-pixel border"),
            ));
        }
        Ok(())
    }
}

/// One line of the loss log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogEntry {
    pub step: usize,
    pub total: f32,
    pub reliability: f32,
    pub cosim: f32,
    pub peaky: f32,
    /// Seconds of training so far (over all sessions of a resumed run).
    pub seconds: f64,
    /// The descriptors' mean AP in the reliability term (see [`crate::loss::ApStats`]); absent
    /// in logs written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ap: Option<f32>,
    /// The mean reliability that weighted that AP.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f32>,
    /// The adaptive rotation range the step's pairs were drawn within, degrees either way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_range_deg: Option<f64>,
}

/// Adam's moments.
#[derive(Debug, Clone)]
struct Adam {
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

/// A training run in progress.
#[allow(missing_debug_implementations)]
pub struct Trainer {
    pub config: TrainConfig,
    pub model: Model,
    /// Steps done.
    pub step: usize,
    pub log: Vec<LogEntry>,
    adam: Adam,
    source: PairSource,
    out: PathBuf,
    dir: PathBuf,
    device: Device,
    seconds_before: f64,
    /// What opening the run found worth saying (a state written before states had checksums).
    pub warnings: Vec<String>,
}

/// The metadata key of the training state's checksum.
const STATE_DIGEST_KEY: &str = "state_sha256";

/// The checksum a training state records: SHA-256 over its step, the log entries up to its
/// step (their losses and rotation ranges, which the adaptive recipe resumes from; not the
/// elapsed seconds, so the state's bytes are a function of the configuration) and every tensor
/// (name, length and little-endian values, in order). A state whose checksum differs is
/// refused on resume. (`config.json` is compared with the settings instead.)
fn state_digest<'a>(
    step: usize,
    log: &[LogEntry],
    tensors: impl Iterator<Item = (&'a str, &'a [f32])>,
) -> Result<String, TrainError> {
    let mut h = ref_dataset_format::hash::Sha256Hasher::new();
    let mut field = |bytes: &[u8]| {
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    field(b"ref-train state v1");
    field(&(step as u64).to_le_bytes());
    for e in log {
        let timeless = LogEntry { seconds: 0.0, ..e.clone() };
        field(&serde_json::to_vec(&timeless).map_err(|e| TrainError::Model(e.to_string()))?);
    }
    for (name, values) in tensors {
        field(name.as_bytes());
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        field(&bytes);
    }
    Ok(h.finish_hex())
}

/// The folder beside `out` that holds the training state.
pub fn state_dir(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".train");
    PathBuf::from(s)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    Ok(ref_dataset_format::write_atomic(path, bytes)?)
}

/// Encodes and writes a safetensors file atomically.
fn save_safetensors(
    path: &Path,
    entries: &[(String, ref_weights::Tensor)],
    meta: std::collections::BTreeMap<String, String>,
) -> Result<(), TrainError> {
    let bytes = ref_weights::encode_safetensors(path, entries, Some(meta)).map_err(|e| TrainError::io(path, e))?;
    write_atomic(path, &bytes)
}

/// Reads a fine-tuning run's starting weights into `model`, after checking that the file is
/// the one recorded and holds this architecture.
fn load_init(model: &mut Model, init: &InitFrom) -> Result<(), TrainError> {
    let (sha256, _) = ref_dataset_format::hash::sha256_file(&init.path)?;
    if sha256 != init.sha256 {
        return Err(TrainError::Conflict {
            path: init.path.clone(),
            problem: format!("changed since the run was configured (SHA-256 {sha256}, recorded {})", init.sha256),
        });
    }
    let ck = ref_weights::load(&init.path).map_err(|e| TrainError::io(&init.path, e))?;
    let arch = crate::model::arch_of_checkpoint(&ck)?;
    if arch != model.arch {
        return Err(TrainError::Conflict {
            path: init.path.clone(),
            problem: format!(
                "holds {} ({}), not the network being trained ({})",
                arch.name(),
                serde_json::to_string(&arch).unwrap_or_default(),
                serde_json::to_string(&model.arch).unwrap_or_default()
            ),
        });
    }
    model.load_weights(&ck)?;
    Ok(())
}

impl Trainer {
    /// Starts a run writing to `out`, or continues the one there when `resume` is set.
    ///
    /// # Errors
    /// A bad configuration; a state folder that exists without `resume` or holds another
    /// configuration; unreadable state.
    pub fn open(config: TrainConfig, out: &Path, resume: bool) -> Result<Trainer, TrainError> {
        config.validate()?;
        let dir = state_dir(out);
        let state = dir.join("state.safetensors");
        let source = PairSource::new(config.data.clone(), config.data_seed)?;
        let device = Device::flex().autodiff();
        let mut model = Model::new(config.arch.clone(), config.seed)?;
        if let Some(init) = config.init.as_ref().filter(|_| !state.exists()) {
            load_init(&mut model, init)?;
        }
        let zeros = |m: &Model| m.params.values.iter().map(|v| vec![0.0; v.len()]).collect::<Vec<_>>();
        let mut t = Trainer {
            adam: Adam { m: zeros(&model), v: zeros(&model) },
            config,
            model: model.clone(),
            step: 0,
            log: Vec::new(),
            source,
            out: out.to_path_buf(),
            dir: dir.clone(),
            device,
            seconds_before: 0.0,
            warnings: Vec::new(),
        };
        if resume && !state.exists() {
            return Err(TrainError::Conflict {
                path: dir,
                problem: "no training state to resume here; run without --resume to start a new run".into(),
            });
        }
        if state.exists() {
            if !resume {
                return Err(TrainError::Conflict {
                    path: dir,
                    problem: "a training run is already here; pass --resume to continue it or remove the folder".into(),
                });
            }
            let saved = saved_config(out)?.ok_or_else(|| TrainError::io(dir.join("config.json"), "missing"))?;
            if saved != t.config {
                return Err(TrainError::Conflict {
                    path: dir,
                    problem: "the run here used other settings (see config.json); only --steps may change on --resume"
                        .into(),
                });
            }
            let ck = ref_weights::load(&state).map_err(|e| TrainError::io(&state, e))?;
            let get = |name: &str, n: usize| -> Result<Vec<f32>, TrainError> {
                let v = ck.require(name).and_then(|t| t.to_f32()).map_err(|e| TrainError::io(&state, e))?;
                if v.len() != n {
                    return Err(TrainError::io(&state, format!("{name} holds {} values, expected {n}", v.len())));
                }
                Ok(v)
            };
            for i in 0..model.params.len() {
                let (name, n) = (model.params.names[i].clone(), model.params.values[i].len());
                model.params.values[i] = get(&format!("p/{name}"), n)?;
                t.adam.m[i] = get(&format!("m/{name}"), n)?;
                t.adam.v[i] = get(&format!("v/{name}"), n)?;
            }
            for (i, r) in model.running.iter_mut().enumerate() {
                r.mean = get(&format!("running_mean/{i}"), r.mean.len())?;
                r.var = get(&format!("running_var/{i}"), r.var.len())?;
            }
            let meta = |k: &str| ck.extra.get(k).and_then(|v| v.as_str()).map(str::to_string);
            t.step = meta("step")
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| TrainError::io(&state, "no step in the metadata"))?;
            t.model = model;
            let log_path = dir.join("log.jsonl");
            let log = ref_files::read_text(&log_path, ref_files::MAX_TEXT_FILE_BYTES)
                .map_err(|e| TrainError::io(&log_path, e))?;
            // Lines past the state's step were written by a run killed before its next state.
            for (i, line) in log.lines().enumerate() {
                let e = serde_json::from_str::<LogEntry>(line)
                    .map_err(|e| TrainError::io(&log_path, format!("line {}: not a log entry: {e}", i + 1)))?;
                if e.step <= t.step {
                    t.log.push(e);
                }
            }
            let values = t.state_values();
            let digest = state_digest(t.step, &t.log, values.iter().map(|(n, v)| (n.as_str(), *v)))?;
            match meta(STATE_DIGEST_KEY) {
                Some(saved) if saved == digest => {}
                Some(_) => {
                    return Err(TrainError::Damaged {
                        path: state.clone(),
                        problem: "damaged: its checksum does not match its tensors and log.jsonl; \
                                  remove the folder to start again"
                            .into(),
                    });
                }
                None => t.warnings.push(format!(
                    "{}: written before training states carried a checksum, so it is resumed unverified; \
                     the next checkpoint records one",
                    state.display()
                )),
            }
            t.seconds_before = t.log.last().map_or(0.0, |e| e.seconds);
        } else if resume && !dir.exists() {
            // Nothing to resume: a fresh start.
        }
        Ok(t)
    }

    /// The adaptive rotation range of the next step, when the recipe has one: a function of
    /// the mean APs logged so far.
    ///
    /// # Errors
    /// A log step without its mean AP (a log written before it was recorded).
    pub fn rotation_range(&self) -> Result<Option<f64>, TrainError> {
        let r = &self.config.data.rotation;
        let Some(adaptive) = r.adaptive.as_ref().filter(|_| r.enabled) else { return Ok(None) };
        let aps: Vec<f32> = self
            .log
            .iter()
            .map(|e| e.ap.ok_or_else(|| TrainError::Model(format!("step {}: no mean AP in the log", e.step))))
            .collect::<Result<_, _>>()?;
        Ok(adaptive.ranges(&aps).last().copied())
    }

    /// The pairs of step `step`, rotated within `range` when given.
    fn batch(&self, step: usize, range: Option<f64>) -> Result<Vec<Pair>, TrainError> {
        let b = self.config.batch as u64;
        (0..b).into_par_iter().map(|k| self.source.pair_within(step as u64 * b + k, range)).collect()
    }

    fn sampler_rng(&self, step: usize) -> Pcg64Mcg {
        let s = (u128::from(self.config.seed) << 64)
            ^ (step as u128).wrapping_mul(0x9e37_79b9_7f4a_7c15_f39c_c060_5ced_c835);
        Pcg64Mcg::new(s | 1)
    }

    /// One optimisation step; returns its log entry.
    pub fn step_once(&mut self, started: Instant) -> Result<LogEntry, TrainError> {
        let range = self.rotation_range()?;
        let pairs = self.batch(self.step, range)?;
        let (w, h) = (pairs[0].a.width as usize, pairs[0].a.height as usize);
        let bsz = pairs.len();
        let mut input = Vec::with_capacity(2 * bsz * 3 * w * h);
        for p in &pairs {
            normalise_into(&p.a.data, &mut input, w * h);
        }
        for p in &pairs {
            normalise_into(&p.b.data, &mut input, w * h);
        }
        let x = Tensor::<4>::from_data(TensorData::new(input, [2 * bsz, 3, h, w]), &self.device);
        let leaves = self.model.leaves(&self.device);
        let (out, stats) = self.model.forward(&leaves, x, true);
        let split = |t: &Tensor<4>, i: usize| t.clone().narrow(0, i * bsz, bsz);
        let o1 = crate::loss::Outputs {
            descriptors: split(&out.descriptors, 0),
            reliability: split(&out.reliability, 0),
            repeatability: split(&out.repeatability, 0),
        };
        let o2 = crate::loss::Outputs {
            descriptors: split(&out.descriptors, 1),
            reliability: split(&out.reliability, 1),
            repeatability: split(&out.repeatability, 1),
        };
        let flows: Vec<&[[f32; 2]]> = pairs.iter().map(|p| p.flow.as_slice()).collect();
        let mut rng = self.sampler_rng(self.step);
        let terms = r2d2_loss(&o1, &o2, &flows, &self.config.loss, &mut rng);
        let scalar = |t: &Tensor<1>| tensor_values(&t.clone().detach()).map(|v| v.first().copied().unwrap_or(f32::NAN));
        let (total, reliability, cosim, peaky) =
            (scalar(&terms.total)?, scalar(&terms.reliability)?, scalar(&terms.cosim)?, scalar(&terms.peaky)?);
        if !total.is_finite() {
            return Err(TrainError::Model(format!("step {}: the loss is {total}", self.step)));
        }
        let grads = terms.total.backward();
        let mut g: Vec<Vec<f32>> = Vec::with_capacity(leaves.len());
        for (leaf, v) in leaves.iter().zip(&self.model.params.values) {
            g.push(match leaf.grad(&grads) {
                Some(t) => tensor_values(&t)?,
                None => vec![0.0; v.len()],
            });
        }
        self.adam_update(&g);
        self.model.update_running(&stats)?;
        self.step += 1;
        let entry = LogEntry {
            step: self.step,
            total,
            reliability,
            cosim,
            peaky,
            seconds: self.seconds_before + started.elapsed().as_secs_f64(),
            ap: Some(terms.ap.ap),
            confidence: Some(terms.ap.confidence),
            rotation_range_deg: range,
        };
        self.log.push(entry.clone());
        Ok(entry)
    }

    /// PyTorch's Adam (betas 0.9, 0.999, eps 1e-8) with L2 weight decay added to the gradient.
    fn adam_update(&mut self, grads: &[Vec<f32>]) {
        let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
        let t = (self.step + 1) as i32;
        let (c1, c2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        let (lr, wd) = (self.config.lr, self.config.weight_decay);
        for (i, g) in grads.iter().enumerate() {
            let p = &mut self.model.params.values[i];
            let (m, v) = (&mut self.adam.m[i], &mut self.adam.v[i]);
            for k in 0..p.len() {
                let gk = f64::from(g[k]) + wd * f64::from(p[k]);
                let mk = b1 * f64::from(m[k]) + (1.0 - b1) * gk;
                let vk = b2 * f64::from(v[k]) + (1.0 - b2) * gk * gk;
                m[k] = mk as f32;
                v[k] = vk as f32;
                let step = lr * (mk / c1) / ((vk / c2).sqrt() + eps);
                p[k] = (f64::from(p[k]) - step) as f32;
            }
        }
    }

    /// The state's tensors by name, in the order the state file lists them.
    fn state_values(&self) -> Vec<(String, &[f32])> {
        let mut out = Vec::new();
        for (i, name) in self.model.params.names.iter().enumerate() {
            out.push((format!("p/{name}"), self.model.params.values[i].as_slice()));
            out.push((format!("m/{name}"), self.adam.m[i].as_slice()));
            out.push((format!("v/{name}"), self.adam.v[i].as_slice()));
        }
        for (i, r) in self.model.running.iter().enumerate() {
            out.push((format!("running_mean/{i}"), r.mean.as_slice()));
            out.push((format!("running_var/{i}"), r.var.as_slice()));
        }
        out
    }

    /// Writes the inference checkpoint, the state and the log.
    pub fn checkpoint(&self) -> Result<(), TrainError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| TrainError::io(&self.dir, e))?;
        if let Some(parent) = self.out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| TrainError::io(parent, e))?;
        }
        let cfg = serde_json::to_vec_pretty(&self.config).map_err(|e| TrainError::Model(e.to_string()))?;
        write_atomic(&self.dir.join("config.json"), &cfg)?;
        let values = self.state_values();
        let entries = values
            .iter()
            .map(|(name, v)| {
                let tensor = ref_weights::Tensor::from_f32(vec![v.len()], v);
                Ok((name.clone(), tensor.map_err(|e| TrainError::Model(e.to_string()))?))
            })
            .collect::<Result<Vec<_>, TrainError>>()?;
        let state = self.dir.join("state.safetensors");
        // The log first: a state never refers to steps the log lacks.
        let mut log = String::new();
        for e in &self.log {
            log.push_str(&serde_json::to_string(e).map_err(|e| TrainError::Model(e.to_string()))?);
            log.push('\n');
        }
        let mut meta = BTreeMap::new();
        meta.insert("step".to_string(), self.step.to_string());
        let digest = state_digest(self.step, &self.log, values.iter().map(|(n, v)| (n.as_str(), *v)))?;
        meta.insert(STATE_DIGEST_KEY.to_string(), digest);
        write_atomic(&self.dir.join("log.jsonl"), log.as_bytes())?;
        let title = format!("{} training loss ({} steps)", self.config.arch.name(), self.step);
        let figure = crate::plot::loss_figure(&title, &self.log).map_err(|e| TrainError::Model(e.to_string()))?;
        for (ext, bytes) in figure.files().map_err(|e| TrainError::Model(e.to_string()))? {
            write_atomic(&self.dir.join(format!("loss.{ext}")), &bytes)?;
        }
        save_safetensors(&state, &entries, meta)?;
        let (tensors, mut meta) = self.model.export()?;
        meta.insert("steps".into(), self.step.to_string());
        meta.insert("train_config".into(), String::from_utf8_lossy(&cfg).into_owned());
        if let Some(init) = &self.config.init {
            let file =
                init.path.file_name().map_or_else(|| init.path.display().to_string(), |n| n.to_string_lossy().into());
            meta.insert("init".into(), format!("{file} (SHA-256 {})", init.sha256));
            if let Some(label) = meta.get_mut("label") {
                // Weights fine-tuned from a published checkpoint carry its licence: say so.
                *label = label.replacen(" trained by ", &format!(" fine-tuned from {file} by "), 1);
            }
        }
        save_safetensors(&self.out, &tensors, meta)?;
        Ok(())
    }

    /// Trains until `steps` steps are done, checkpointing every `checkpoint_every` steps and at
    /// the end; `on_step` sees every log entry.
    pub fn run(&mut self, steps: usize, mut on_step: impl FnMut(&LogEntry)) -> Result<(), TrainError> {
        crate::memory::keep_freed_memory();
        let started = Instant::now();
        while self.step < steps {
            let e = self.step_once(started)?;
            on_step(&e);
            if self.step.is_multiple_of(self.config.checkpoint_every) || self.step == steps {
                self.checkpoint()?;
            }
        }
        if self.step == steps && !self.out.exists() {
            self.checkpoint()?;
        }
        Ok(())
    }
}

/// The settings of the run whose state is beside `out` (its `config.json`), if there is one.
///
/// # Errors
/// An unreadable or malformed `config.json`.
pub fn saved_config(out: &Path) -> Result<Option<TrainConfig>, TrainError> {
    let path = state_dir(out).join("config.json");
    if !path.is_file() {
        return Ok(None);
    }
    read_json(&path).map(Some)
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, TrainError> {
    let s = ref_files::read_text(path, ref_files::MAX_TEXT_FILE_BYTES).map_err(|e| TrainError::io(path, e))?;
    serde_json::from_str(&s).map_err(|e| TrainError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recipes_differ_only_in_architecture_and_rotation() {
        let (Some(r), Some(s)) = (TrainConfig::recipe("ref"), TrainConfig::recipe("rord-style")) else {
            panic!("both recipes exist");
        };
        assert!(!r.data.rotation.enabled && s.data.rotation.enabled);
        let a = s.data.rotation.adaptive.clone().unwrap_or_else(|| panic!("RoRD-style's range adapts"));
        assert_eq!((a.start_deg, a.window, a.min_ap), (0.0, 25, s.loss.base));
        assert!((180.0 / a.step_deg - 400.0).abs() < 1e-9, "the full circle in 400 steps at the earliest");
        let mut same = s.clone();
        same.arch = r.arch.clone();
        same.data.rotation = r.data.rotation.clone();
        assert_eq!(same, r);
    }

    #[test]
    fn a_config_saved_before_the_ramp_existed_still_resumes() {
        // The shipped ReF run's config.json was written before `rotation.ramp_pairs` existed.
        let saved: TrainConfig =
            serde_json::from_str(include_str!("../../../weights/ref.safetensors.train/config.json"))
                .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(Some(saved), TrainConfig::recipe("ref"));
    }
}
