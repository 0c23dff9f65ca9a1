//! The two trainable networks, on burn tensors, and their export to the checkpoint forms
//! `ref-nets` loads for inference:
//!
//! - **RoRD-style** ([`Arch::RordStyle`]): R2D2's `Quad_L2Net_ConfCFS` (the same layers as
//!   `ref_nets::r2d2`), BatchNorm without affine parameters as in R2D2, heads on the squared
//!   raw descriptors. Exported as an R2D2 safetensors file with its `net` string, so the R2D2
//!   loader reads it unchanged.
//! - **ReF** ([`Arch::Ref`]): the C8-steerable network of `ref_nets::refnet`. The trainable
//!   parameters are e2cnn's: per layer the basis coefficients (`weights`), one bias per output
//!   field, and InnerBatchNorm's per-field affine. Every forward pass expands the filters from
//!   the coefficients and the fixed C8 basis (`ref_nets::steerable`, equal to e2cnn's
//!   `sampled_basis`), so every filter stays in the steerable subspace whatever the optimiser
//!   does. Exported in e2cnn's "train form" (coefficients plus `sampled_basis`), with the
//!   architecture in the metadata.
//!
//! Parameters live on the host as flat `f32` vectors ([`Params`]); each step turns them into
//! leaves of burn's autodiff graph ([`Model::leaves`]). BatchNorm normalises with the batch's
//! statistics in training and updates running statistics (momentum 0.1, unbiased variance), as
//! PyTorch does.

use std::collections::BTreeMap;

use burn::tensor::activation::{relu, sigmoid, softplus};
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use rand_pcg::Pcg64Mcg;
use ref_nets::r2d2::{IMAGENET_MEAN, IMAGENET_STD, LayerSpec, R2d2Arch};
use ref_nets::refnet::{C8, RefArch, expand_filter};
use ref_nets::steerable::{Basis, Cyclic, FieldType, block_basis, regular_bias_expansion};
use serde::{Deserialize, Serialize};

use crate::TrainError;
use crate::conv::conv2d;
use crate::loss::Outputs;
use crate::norm::{EPS, batch_norm_train};

/// Which network to train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Arch {
    /// The R2D2 architecture, trained with rotation augmentation.
    RordStyle { mchan: usize, dim: usize },
    /// The C_N-steerable ReF network, trained without it: regular fields and dilation per
    /// layer, the side of every filter and the group order N (runs saved before these settings
    /// existed had 3 and 8).
    Ref {
        fields: Vec<usize>,
        dilations: Vec<usize>,
        #[serde(default = "three")]
        kernel: usize,
        #[serde(default = "eight")]
        group: usize,
        /// Standard convolutions after group pooling (the paper's ablation); runs saved
        /// before this setting existed had none.
        #[serde(default)]
        post_convs: usize,
    },
}

fn three() -> usize {
    3
}

fn eight() -> usize {
    C8
}

impl Arch {
    /// The default architecture for `--arch NAME` (`ref` or `rord-style`).
    pub fn named(name: &str) -> Option<Arch> {
        match name {
            "ref" => Some(Arch::Ref {
                fields: vec![4, 4, 8, 8, 32],
                dilations: vec![1, 1, 2, 2, 4],
                kernel: 3,
                group: C8,
                post_convs: 0,
            }),
            "rord-style" | "rord" => Some(Arch::RordStyle { mchan: 2, dim: 128 }),
            _ => None,
        }
    }

    /// Why these settings do not describe a network, if they do not.
    pub fn problem(&self) -> Option<String> {
        match self {
            Arch::RordStyle { mchan, dim } => {
                (*mchan == 0 || *dim == 0).then(|| "mchan and dim must be positive".into())
            }
            Arch::Ref { .. } => self.ref_arch().and_then(|a| a.problem()),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Arch::RordStyle { .. } => "rord-style",
            Arch::Ref { .. } => "ref",
        }
    }

    /// ReF's settings in the form `ref-nets` builds the network from.
    pub fn ref_arch(&self) -> Option<RefArch> {
        match self {
            Arch::Ref { fields, dilations, kernel, group, post_convs } => Some(RefArch {
                fields: fields.clone(),
                dilations: dilations.clone(),
                kernel: *kernel,
                group: *group,
                post_convs: *post_convs,
            }),
            Arch::RordStyle { .. } => None,
        }
    }

    fn r2d2(&self) -> Option<R2d2Arch> {
        match self {
            Arch::RordStyle { mchan, dim } => Some(R2d2Arch { fast: false, mchan: *mchan, dim: *dim, relu22: false }),
            Arch::Ref { .. } => None,
        }
    }
}

/// Named flat parameter vectors with their shapes.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub names: Vec<String>,
    pub shapes: Vec<Vec<usize>>,
    pub values: Vec<Vec<f32>>,
}

impl Params {
    fn new() -> Params {
        Params { names: Vec::new(), shapes: Vec::new(), values: Vec::new() }
    }

    fn push(&mut self, name: String, shape: Vec<usize>, values: Vec<f32>) -> usize {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        self.names.push(name);
        self.shapes.push(shape);
        self.values.push(values);
        self.values.len() - 1
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Total number of scalars.
    pub fn count(&self) -> usize {
        self.values.iter().map(Vec::len).sum()
    }
}

/// One convolution of a trainable network.
#[derive(Debug, Clone)]
struct Layer {
    cin: usize,
    cout: usize,
    kernel: usize,
    dilation: usize,
    padding: usize,
    relu: bool,
    /// Index of the weight (R2D2) or coefficient (ReF) parameter, and of the bias.
    weight: usize,
    bias: usize,
    /// BatchNorm: affine parameters (ReF only) and the running-statistics buffer index.
    bn: Option<Bn>,
    /// ReF: the basis and the field counts.
    steer: Option<Steer>,
}

#[derive(Debug, Clone, Copy)]
struct Bn {
    affine: Option<(usize, usize)>,
    stats: usize,
    /// Channels per statistic: 1 (BatchNorm2d) or N (e2cnn's InnerBatchNorm over a field).
    group: usize,
}

#[derive(Debug, Clone)]
struct Steer {
    /// `D x (N * i * k * k)`, row-major.
    basis: Vec<f32>,
    dims: [usize; 4],
    n_out: usize,
    n_in: usize,
    in_type: FieldType,
    group: Cyclic,
}

/// A checkpoint's named tensors and its safetensors metadata.
pub type Exported = (Vec<(String, ref_weights::Tensor)>, BTreeMap<String, String>);

/// BatchNorm running statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Running {
    pub mean: Vec<f32>,
    pub var: Vec<f32>,
}

/// A trainable network: architecture, parameters and BatchNorm statistics.
#[derive(Debug, Clone)]
pub struct Model {
    pub arch: Arch,
    pub params: Params,
    pub running: Vec<Running>,
    layers: Vec<Layer>,
    /// ReF: the first layer after group pooling (`layers.len()` when none follows it).
    pooled_at: usize,
    clf: (usize, usize),
    sal: (usize, usize),
    dim: usize,
}

/// PyTorch's default convolution init: weight and bias uniform in `+-1/sqrt(fan_in)`.
fn torch_default(rng: &mut Pcg64Mcg, n: usize, fan_in: usize) -> Vec<f32> {
    let bound = 1.0 / (fan_in as f32).sqrt();
    (0..n).map(|_| rng.random_range(-bound..bound)).collect()
}

fn gaussian(rng: &mut Pcg64Mcg) -> f32 {
    // Box-Muller; the first of the pair.
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Runs once, outside the graph: the batch statistics to fold into the running ones.
#[derive(Debug, Clone)]
pub struct BatchStats {
    pub mean: Tensor<1>,
    pub var: Tensor<1>,
    pub count: usize,
}

impl Model {
    /// A freshly initialised network (`seed` decides every value).
    pub fn new(arch: Arch, seed: u64) -> Result<Model, TrainError> {
        let mut rng = Pcg64Mcg::new(0xcafe_f00d_d15e_a5e5_u128 ^ (u128::from(seed) << 32));
        let mut params = Params::new();
        let mut running = Vec::new();
        let mut layers = Vec::new();
        let dim;
        let mut pooled_at = usize::MAX;
        match &arch {
            Arch::RordStyle { .. } => {
                let r = arch.r2d2().ok_or_else(|| TrainError::Model("not an R2D2 architecture".into()))?;
                if r.mchan == 0 || r.dim == 0 {
                    return Err(TrainError::Model("mchan and dim must be positive".into()));
                }
                for s in r.layers() {
                    let LayerSpec { index, cin, cout, kernel, dilation, padding, bn, relu, .. } = s;
                    let fan = cin * kernel * kernel;
                    let weight = params.push(
                        format!("ops.{index}.weight"),
                        vec![cout, cin, kernel, kernel],
                        torch_default(&mut rng, cout * fan, fan),
                    );
                    let bias = params.push(format!("ops.{index}.bias"), vec![cout], torch_default(&mut rng, cout, fan));
                    let bn = bn.then(|| {
                        running.push(Running { mean: vec![0.0; cout], var: vec![1.0; cout] });
                        Bn { affine: None, stats: running.len() - 1, group: 1 }
                    });
                    layers.push(Layer { cin, cout, kernel, dilation, padding, relu, weight, bias, bn, steer: None });
                }
                dim = r.dim;
            }
            Arch::Ref { fields, dilations, kernel, group, post_convs } => {
                let ref_arch = arch.ref_arch().ok_or_else(|| TrainError::Model("not a ReF architecture".into()))?;
                if let Some(problem) = ref_arch.problem() {
                    return Err(TrainError::Model(format!("ReF: {problem}")));
                }
                let (k, order, cyclic) = (*kernel, *group, ref_arch.cyclic());
                let mut n_in = 0usize;
                for (l, (&n_out, &d)) in fields.iter().zip(dilations).enumerate() {
                    let in_type = if n_in == 0 { FieldType::Trivial } else { FieldType::Regular };
                    let fields_in = if n_in == 0 { 3 } else { n_in };
                    let basis: Basis = block_basis(cyclic, in_type, k, d);
                    let (cin, cout) = (fields_in * in_type.size(cyclic), n_out * order);
                    let count = basis.coefficients(n_out, fields_in);
                    // Generalised He init: scale the coefficients so that the expanded filter
                    // has variance 2 / fan_in.
                    let raw: Vec<f32> = (0..count).map(|_| gaussian(&mut rng)).collect();
                    let w = basis.expand(&raw, n_out, fields_in);
                    let ms = w.iter().map(|v| f64::from(v * v)).sum::<f64>() / w.len() as f64;
                    let scale = ((2.0 / (cin * k * k) as f64) / ms.max(1e-30)).sqrt() as f32;
                    let coef: Vec<f32> = raw.iter().map(|v| v * scale).collect();
                    let conv = 3 * l;
                    let weight = params.push(format!("body.{conv}.weights"), vec![count], coef);
                    let bias = params.push(format!("body.{conv}.bias"), vec![n_out], vec![0.0; n_out]);
                    let norm = format!("body.{}.batch_norm_[{order}]", conv + 1);
                    let g = params.push(format!("{norm}.weight"), vec![n_out], vec![1.0; n_out]);
                    let b = params.push(format!("{norm}.bias"), vec![n_out], vec![0.0; n_out]);
                    running.push(Running { mean: vec![0.0; n_out], var: vec![1.0; n_out] });
                    let bn = Some(Bn { affine: Some((g, b)), stats: running.len() - 1, group: order });
                    let dims = basis.dims;
                    let steer = Steer { basis: basis.data, dims, n_out, n_in: fields_in, in_type, group: cyclic };
                    layers.push(Layer {
                        cin,
                        cout,
                        kernel: k,
                        dilation: d,
                        padding: ref_arch.padding(d),
                        relu: true,
                        weight,
                        bias,
                        bn,
                        steer: Some(steer),
                    });
                    n_in = n_out;
                }
                dim = n_in;
                pooled_at = layers.len();
                // The ablation's standard convolutions on the pooled map, initialised as PyTorch.
                for j in 0..*post_convs {
                    let last = j + 1 == *post_convs;
                    let fan = dim * 9;
                    let weight = params.push(
                        format!("post.{j}.conv.weight"),
                        vec![dim, dim, 3, 3],
                        torch_default(&mut rng, dim * fan, fan),
                    );
                    let bias = params.push(format!("post.{j}.conv.bias"), vec![dim], torch_default(&mut rng, dim, fan));
                    let bn = (!last).then(|| {
                        let g = params.push(format!("post.{j}.bn.weight"), vec![dim], vec![1.0; dim]);
                        let b = params.push(format!("post.{j}.bn.bias"), vec![dim], vec![0.0; dim]);
                        running.push(Running { mean: vec![0.0; dim], var: vec![1.0; dim] });
                        Bn { affine: Some((g, b)), stats: running.len() - 1, group: 1 }
                    });
                    let (cin, cout, kernel, dilation, padding, relu) = (dim, dim, 3, 1, 1, !last);
                    layers.push(Layer { cin, cout, kernel, dilation, padding, relu, weight, bias, bn, steer: None });
                }
            }
        }
        let head = |params: &mut Params, rng: &mut Pcg64Mcg, name: &str, o: usize| {
            let w = params.push(format!("{name}.weight"), vec![o, dim, 1, 1], torch_default(rng, o * dim, dim));
            let b = params.push(format!("{name}.bias"), vec![o], torch_default(rng, o, dim));
            (w, b)
        };
        let clf = head(&mut params, &mut rng, "clf", 2);
        let sal = head(&mut params, &mut rng, "sal", 1);
        Ok(Model { arch, params, running, layers, pooled_at, clf, sal, dim })
    }

    /// Descriptor dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The parameters as autodiff leaves on `device` (flat, one per parameter); `device` must
    /// be an autodiff device (`Device::flex().autodiff()`).
    pub fn leaves(&self, device: &Device) -> Vec<Tensor<1>> {
        self.params
            .values
            .iter()
            .map(|v| Tensor::<1>::from_data(TensorData::new(v.clone(), [v.len()]), device).require_grad())
            .collect()
    }

    /// The expanded OIHW filter of layer `l` from its (leaf) parameter.
    fn filter(&self, l: &Layer, p: &[Tensor<1>], device: &Device) -> Tensor<4> {
        let w = p[l.weight].clone();
        match &l.steer {
            None => w.reshape([l.cout, l.cin, l.kernel, l.kernel]),
            Some(s) => {
                let [d, o, i, taps] = s.dims;
                let basis = Tensor::<2>::from_data(TensorData::new(s.basis.clone(), [d, o * i * taps]), device);
                let coef = w.reshape([s.n_out * s.n_in, d]);
                coef.matmul(basis)
                    .reshape([s.n_out, s.n_in, o, i * taps])
                    .swap_dims(1, 2)
                    .reshape([l.cout, l.cin, l.kernel, l.kernel])
            }
        }
    }

    fn conv_bias(&self, l: &Layer, p: &[Tensor<1>], device: &Device) -> Tensor<1> {
        let b = p[l.bias].clone();
        match &l.steer {
            None => b,
            Some(s) => {
                let be = Tensor::<2>::from_data(
                    TensorData::new(regular_bias_expansion(s.group, s.n_out), [l.cout, s.n_out]),
                    device,
                );
                be.matmul(b.reshape([s.n_out, 1])).reshape([l.cout])
            }
        }
    }

    /// The forward pass on a normalised `B x 3 x H x W` batch. In training mode BatchNorm uses
    /// the batch's statistics and returns them (detached), one per BatchNorm, for
    /// [`Model::update_running`].
    pub fn forward(&self, p: &[Tensor<1>], input: Tensor<4>, train: bool) -> (Outputs, Vec<BatchStats>) {
        let device = input.device();
        let mut x = input;
        let mut stats = Vec::new();
        for (li, l) in self.layers.iter().enumerate() {
            if li == self.pooled_at {
                x = self.group_pool(x);
            }
            let opts = ConvOptions::new([1, 1], [l.padding, l.padding], [l.dilation, l.dilation], 1);
            x = conv2d(x, self.filter(l, p, &device), self.conv_bias(l, p, &device), opts);
            match l.bn {
                Some(bn) if train => {
                    // Batch statistics, normalisation, affine and ReLU in one graph operation.
                    let [b, c, h, w] = x.dims();
                    let groups = c / bn.group;
                    let (gamma, beta) = match bn.affine {
                        Some((gi, bi)) => (p[gi].clone(), p[bi].clone()),
                        None => (Tensor::<1>::ones([groups], &device), Tensor::<1>::zeros([groups], &device)),
                    };
                    let n = batch_norm_train(x, gamma, beta, bn.group, l.relu);
                    stats.push(BatchStats { mean: n.mean, var: n.var, count: b * bn.group * h * w });
                    x = n.y;
                    continue;
                }
                Some(bn) => {
                    let [b, c, h, w] = x.dims();
                    let groups = c / bn.group;
                    let g = x.reshape([b, groups, bn.group * h * w]);
                    let r = &self.running[bn.stats];
                    let column = |v: &[f32]| {
                        Tensor::<1>::from_data(TensorData::new(v.to_vec(), [groups]), &device).reshape([1, groups, 1])
                    };
                    let mut y = (g - column(&r.mean)) / column(&r.var).add_scalar(EPS).sqrt();
                    if let Some((gi, bi)) = bn.affine {
                        y = y * p[gi].clone().reshape([1, groups, 1]) + p[bi].clone().reshape([1, groups, 1]);
                    }
                    x = y.reshape([b, c, h, w]);
                }
                None => {}
            }
            if l.relu {
                x = relu(x);
            }
        }
        let raw = if self.pooled_at == self.layers.len() { self.group_pool(x) } else { x };
        let norm = raw.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
        let descriptors = raw.clone() / norm;
        // R2D2 applies its heads to the raw output squared, ReF to the normalised descriptors.
        let sq = match &self.arch {
            Arch::RordStyle { .. } => raw.powi_scalar(2),
            Arch::Ref { .. } => descriptors.clone().powi_scalar(2),
        };
        let head = |(w, b): (usize, usize), o: usize| {
            conv2d(
                sq.clone(),
                p[w].clone().reshape([o, self.dim, 1, 1]),
                p[b].clone(),
                ConvOptions::new([1, 1], [0, 0], [1, 1], 1),
            )
        };
        let z = head(self.clf, 2);
        let reliability = sigmoid(z.clone().narrow(1, 1, 1) - z.narrow(1, 0, 1));
        let s = softplus(head(self.sal, 1), 1.0);
        let repeatability = s.clone() / s.add_scalar(1.0);
        (Outputs { descriptors, reliability, repeatability }, stats)
    }

    /// ReF's group max pooling over each field's orientation channels.
    fn group_pool(&self, x: Tensor<4>) -> Tensor<4> {
        match &self.arch {
            Arch::RordStyle { .. } => x,
            Arch::Ref { group: n, .. } => {
                let (n, [b, c, h, w]) = (*n, x.dims());
                x.reshape([b, c / n, n, h * w]).max_dim(2).reshape([b, c / n, h, w])
            }
        }
    }

    /// Folds a step's batch statistics into the running ones (PyTorch: momentum 0.1, unbiased
    /// variance).
    pub fn update_running(&mut self, stats: &[BatchStats]) -> Result<(), TrainError> {
        let mut k = 0;
        for l in &self.layers {
            let Some(bn) = l.bn else { continue };
            let s = stats.get(k).ok_or_else(|| TrainError::Model("missing BatchNorm statistics".into()))?;
            k += 1;
            let mean = tensor_values(&s.mean)?;
            let var = tensor_values(&s.var)?;
            let unbias = s.count as f32 / (s.count.max(2) - 1) as f32;
            let r = &mut self.running[bn.stats];
            for (i, (m, v)) in mean.iter().zip(&var).enumerate() {
                r.mean[i] = 0.9 * r.mean[i] + 0.1 * m;
                r.var[i] = 0.9 * r.var[i] + 0.1 * v * unbias;
            }
        }
        Ok(())
    }

    /// The checkpoint `ref-nets` loads: tensors and safetensors metadata.
    pub fn export(&self) -> Result<Exported, TrainError> {
        let t = |shape: Vec<usize>, v: &[f32]| {
            ref_weights::Tensor::from_f32(shape, v).map_err(|e| TrainError::Model(e.to_string()))
        };
        let mut out = Vec::new();
        for (i, name) in self.params.names.iter().enumerate() {
            out.push((name.clone(), t(self.params.shapes[i].clone(), &self.params.values[i])?));
        }
        let mut meta = BTreeMap::new();
        meta.insert("trained_by".into(), "ref-dataset train".into());
        // Detection by score rank alone (thresholds 0, then top-k): a young network's
        // confidences sit below R2D2's absolute 0.7, tuned to R2D2's own training, which would
        // keep none of its keypoints. `ref-nets` applies these unless the settings give others.
        meta.insert("reliability_thr".into(), "0".into());
        meta.insert("repeatability_thr".into(), "0".into());
        meta.insert("arch".into(), serde_json::to_string(&self.arch).map_err(|e| TrainError::Model(e.to_string()))?);
        // BatchNorm statistics under the names `running_prefixes` gives (the file's tensors are
        // stored sorted by name, so their order here does not reach the bytes).
        for (i, prefix) in self.running_prefixes()?.iter().enumerate() {
            let run = &self.running[i];
            out.push((format!("{prefix}.running_mean"), t(vec![run.mean.len()], &run.mean)?));
            out.push((format!("{prefix}.running_var"), t(vec![run.var.len()], &run.var)?));
        }
        match &self.arch {
            Arch::RordStyle { .. } => {
                let r = self.arch.r2d2().ok_or_else(|| TrainError::Model("not R2D2".into()))?;
                meta.insert("net".into(), r.net_string());
                meta.insert(
                    "label".into(),
                    "RoRD-style (R2D2 architecture trained by ref-dataset with rotation augmentation)".into(),
                );
            }
            Arch::Ref { .. } => {
                for (li, l) in self.layers.iter().enumerate() {
                    let Some(s) = &l.steer else { continue };
                    let conv = 3 * li;
                    let key = format!(
                        "body.{conv}._basisexpansion.block_expansion_('{}', 'regular').sampled_basis",
                        s.in_type.e2cnn_name()
                    );
                    out.push((key, t(s.dims.to_vec(), &s.basis)?));
                    out.push((
                        format!("body.{conv}.bias_expansion"),
                        t(vec![l.cout, s.n_out], &regular_bias_expansion(s.group, s.n_out))?,
                    ));
                }
                let ref_arch = self.arch.ref_arch().ok_or_else(|| TrainError::Model("not ReF".into()))?;
                meta.insert(
                    "ref_arch".into(),
                    serde_json::to_string(&ref_arch).map_err(|e| TrainError::Model(e.to_string()))?,
                );
                let post = match ref_arch.post_convs {
                    0 => String::new(),
                    n => format!(" + {n} standard convolutions after group pooling"),
                };
                meta.insert(
                    "label".into(),
                    format!(
                        "ReF (C{}-steerable{post}, trained by ref-dataset without rotation augmentation)",
                        ref_arch.group
                    ),
                );
            }
        }
        Ok((out, meta))
    }

    /// The checkpoint key prefix of each BatchNorm's running statistics, in the order of
    /// [`Model::running`]: `ops.N` (R2D2's `nn.BatchNorm2d` after convolution `N - 1`),
    /// `body.N.batch_norm_[G]` (e2cnn's InnerBatchNorm) or `post.J.bn`.
    fn running_prefixes(&self) -> Result<Vec<String>, TrainError> {
        let mut names = vec![String::new(); self.running.len()];
        let specs = self.arch.r2d2().map(|r| r.layers());
        for (li, l) in self.layers.iter().enumerate() {
            let Some(bn) = l.bn else { continue };
            let name = match (&specs, &l.steer) {
                (Some(specs), _) => {
                    let s = specs.get(li).ok_or_else(|| TrainError::Model("R2D2 layers out of step".into()))?;
                    format!("ops.{}", s.index + 1)
                }
                (None, Some(s)) => format!("body.{}.batch_norm_[{}]", 3 * li + 1, s.group.order),
                (None, None) => format!("post.{}.bn", li - self.pooled_at),
            };
            let slot = names.get_mut(bn.stats).ok_or_else(|| TrainError::Model("BatchNorm out of step".into()))?;
            *slot = name;
        }
        Ok(names)
    }

    /// Replaces every trainable parameter and BatchNorm statistic with the checkpoint's (the
    /// start of a fine-tuning run, `ref-dataset train --init`): each under the name this
    /// network exports it by, with `module.` prefixes (`nn.DataParallel`'s) removed, and of the
    /// same shape. The fixed C_N basis is not read: it follows from the architecture, which
    /// [`arch_of_checkpoint`] reads from the same file. Returns the number of values read.
    ///
    /// # Errors
    /// A missing tensor, a tensor of another shape, or values that are not finite.
    pub fn load_weights(&mut self, ck: &ref_weights::Checkpoint) -> Result<usize, TrainError> {
        let ck = ck.clone().strip_prefix("module.");
        let path = ck.path.clone();
        let read = |name: &str, shape: &[usize]| -> Result<Vec<f32>, TrainError> {
            let tensor = ck.require(name).map_err(|e| TrainError::io(&path, e))?;
            let n: usize = shape.iter().product();
            // e2cnn stores the basis coefficients flat; R2D2 its filters as OIHW.
            if tensor.shape.as_slice() != shape && !(shape.len() == 1 && tensor.shape.iter().product::<usize>() == n) {
                return Err(TrainError::io(
                    &path,
                    format!(
                        "`{name}` has shape {:?}, this network needs {shape:?} (another architecture?)",
                        tensor.shape
                    ),
                ));
            }
            let values = tensor.to_f32().map_err(|e| TrainError::io(&path, e))?;
            if let Some(bad) = values.iter().position(|v| !v.is_finite()) {
                return Err(TrainError::io(&path, format!("`{name}`: value {bad} is {}", values[bad])));
            }
            Ok(values)
        };
        let mut count = 0;
        let mut params = self.params.clone();
        for i in 0..params.len() {
            params.values[i] = read(&params.names[i], &params.shapes[i])?;
            count += params.values[i].len();
        }
        let mut running = self.running.clone();
        for (r, prefix) in running.iter_mut().zip(self.running_prefixes()?) {
            r.mean = read(&format!("{prefix}.running_mean"), &[r.mean.len()])?;
            r.var = read(&format!("{prefix}.running_var"), &[r.var.len()])?;
            if let Some(bad) = r.var.iter().position(|v| *v < 0.0) {
                return Err(TrainError::io(&path, format!("`{prefix}.running_var`: value {bad} is negative")));
            }
            count += r.mean.len() + r.var.len();
        }
        self.params = params;
        self.running = running;
        Ok(count)
    }

    /// The filters of every layer as plain OIHW arrays (for the equivariance checks).
    pub fn expanded_filters(&self) -> Vec<Vec<f32>> {
        self.layers
            .iter()
            .map(|l| match &l.steer {
                None => self.params.values[l.weight].clone(),
                Some(s) => expand_filter(&self.params.values[l.weight], &s.basis, s.dims, s.n_out, s.n_in),
            })
            .collect()
    }
}

/// The network a checkpoint holds, as a training architecture: an R2D2 checkpoint's `net`
/// entry (the official `.pt` files, or RoRD-style weights this crate exported) gives
/// [`Arch::RordStyle`]; the `ref_arch` metadata of a ReF checkpoint this crate exported gives
/// [`Arch::Ref`].
///
/// # Errors
/// Neither entry, or an R2D2 network the training model does not build
/// (`Fast_Quad_L2Net_ConfCFS`, `relu22=True`).
pub fn arch_of_checkpoint(ck: &ref_weights::Checkpoint) -> Result<Arch, TrainError> {
    let text = |key: &str| ck.extra.get(key).and_then(|v| v.as_str()).map(str::to_string);
    let wrong = |problem: String| TrainError::io(&ck.path, problem);
    if let Some(net) = text("net") {
        let r = R2d2Arch::parse(&net).map_err(|e| wrong(format!("its `net` entry: {e}")))?;
        if r.fast || r.relu22 {
            return Err(wrong(format!("`{net}`: training builds `Quad_L2Net_ConfCFS` without relu22 only")));
        }
        return Ok(Arch::RordStyle { mchan: r.mchan, dim: r.dim });
    }
    if let Some(json) = text("ref_arch") {
        let r: RefArch = serde_json::from_str(&json).map_err(|e| wrong(format!("its `ref_arch` entry: {e}")))?;
        let arch = Arch::Ref {
            fields: r.fields,
            dilations: r.dilations,
            kernel: r.kernel,
            group: r.group,
            post_convs: r.post_convs,
        };
        if let Some(problem) = arch.problem() {
            return Err(wrong(format!("its `ref_arch` entry: {problem}")));
        }
        return Ok(arch);
    }
    Err(wrong(
        "no `net` entry (an R2D2 checkpoint) and no `ref_arch` metadata (a ReF checkpoint `ref-dataset train` wrote): \
         cannot tell which network it holds"
            .into(),
    ))
}

/// A 1-D tensor's values.
pub fn tensor_values(t: &Tensor<1>) -> Result<Vec<f32>, TrainError> {
    t.clone().into_data().try_into_vec_as::<f32>().map_err(|e| TrainError::Model(format!("{e:?}")))
}

/// `ToTensor()` then ImageNet `Normalize` of RGB rows into `out` (`3 x H x W`).
pub fn normalise_into(rgb: &[u8], out: &mut Vec<f32>, hw: usize) {
    let start = out.len();
    out.resize(start + 3 * hw, 0.0);
    for (i, p) in rgb.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[start + c * hw + i] = (f32::from(p[c]) / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
}
