//! Training-mode BatchNorm (with batch statistics) and the ReLU after it, as one operation of
//! burn's autodiff graph.
//!
//! Written as burn tensor operations, the normalisation takes about ten passes over the
//! activations forward (two means, a difference, a square, a square root, a division, the
//! affine, the ReLU) and more backward, each into a fresh tensor: after the convolutions
//! moved to `ref-train::conv` these were a third of a training step. Here the forward is two
//! passes (the statistics, then the output) and the backward two (the sums the gradient needs,
//! then the input gradient), over one image and channel plane at a time in parallel, the sums
//! accumulated in f64 per plane and combined in a fixed order, so the result does not depend on
//! the thread count.
//!
//! Statistics are taken per group of `group` consecutive channels over the batch and the
//! plane: `group = 1` is PyTorch's `BatchNorm2d`, `group = 8` e2cnn's `InnerBatchNorm` on
//! regular C8 fields. The variance is the biased one (what normalises the batch); the caller
//! folds the unbiased one into the running statistics, as PyTorch does.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, Flex, backend_extension};
use burn::tensor::Tensor;
use burn::tensor::activation::relu;
use rayon::prelude::*;

use crate::flex::{on_flex_f32, tensor, values};

/// PyTorch's and e2cnn's epsilon.
pub const EPS: f64 = 1e-5;

/// `relu?(gamma * (x - mean) / sqrt(var + eps) + beta)` with the batch's statistics.
#[backend_extension(Flex, Autodiff)]
pub trait TrainNorm: Backend {
    /// For `x` of `N x C x H x W` and `gamma`, `beta` of `C / group`: the output and the
    /// statistics it used (mean and biased variance, `C / group` each, not differentiable).
    fn train_batch_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        group: usize,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// The shape of a normalisation: images, channels, plane size, channels per statistic.
#[derive(Debug, Clone, Copy)]
struct Shape {
    n: usize,
    c: usize,
    plane: usize,
    group: usize,
}

impl Shape {
    fn of(x: &FlexTensor, group: usize) -> Shape {
        let s = x.layout().shape();
        let (n, c) = (s[0], s[1]);
        let plane = (2..s.num_dims()).map(|i| s[i]).product();
        assert!(group > 0 && c % group == 0, "train_batch_norm: {c} channels in groups of {group}");
        Shape { n, c, plane, group }
    }

    fn groups(&self) -> usize {
        self.c / self.group
    }

    /// Values per statistic.
    fn count(&self) -> f64 {
        (self.n * self.group * self.plane) as f64
    }

    /// Per statistic, the sum of `f(plane)` over its planes (image-major plane index), taken
    /// in plane order after computing the planes in parallel, so deterministic.
    fn sums<const K: usize>(&self, f: impl Fn(usize) -> [f64; K] + Sync + Send) -> Vec<[f64; K]> {
        let planes: Vec<[f64; K]> = (0..self.n * self.c).into_par_iter().map(&f).collect();
        let mut out = vec![[0.0; K]; self.groups()];
        for (p, s) in planes.iter().enumerate() {
            let g = (p % self.c) / self.group;
            for k in 0..K {
                out[g][k] += s[k];
            }
        }
        out
    }
}

/// Sums `f` over `values` in f32 runs of 64 (which vectorise), the runs' sums in f64.
fn chunked_sum(values: &[f32], f: impl Fn(f32) -> f32) -> f64 {
    values.chunks(64).map(|c| f64::from(c.iter().map(|&v| f(v)).sum::<f32>())).sum()
}

/// Mean and inverse standard deviation per statistic, and the biased variance.
fn statistics(s: Shape, x: &[f32]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let n = s.count();
    let sums = s.sums(|p| [chunked_sum(&x[p * s.plane..(p + 1) * s.plane], |v| v)]);
    let mean: Vec<f32> = sums.iter().map(|v| (v[0] / n) as f32).collect();
    let sq = s.sums(|p| {
        let m = mean[(p % s.c) / s.group];
        [chunked_sum(&x[p * s.plane..(p + 1) * s.plane], |v| (v - m) * (v - m))]
    });
    let var: Vec<f64> = sq.iter().map(|v| v[0] / n).collect();
    let invstd = var.iter().map(|v| (1.0 / (v + EPS).sqrt()) as f32).collect();
    (mean, invstd, var.iter().map(|&v| v as f32).collect())
}

/// The forward pass: output, mean, inverse standard deviation and biased variance.
fn normalise(x: &FlexTensor, gamma: &FlexTensor, beta: &FlexTensor, group: usize, relu: bool) -> Forward {
    let s = Shape::of(x, group);
    let shape = x.layout().shape().to_vec();
    let xv = values(x);
    let (gamma, beta) = (values(gamma), values(beta));
    let (mean, invstd, var) = statistics(s, &xv);
    let mut y = vec![0.0f32; xv.len()];
    y.par_chunks_mut(s.plane).zip(xv.par_chunks(s.plane)).enumerate().for_each(|(p, (dst, src))| {
        let g = (p % s.c) / s.group;
        let scale = invstd[g] * gamma[g];
        let (m, b) = (mean[g], beta[g]);
        for (o, &v) in dst.iter_mut().zip(src) {
            let z = (v - m) * scale + b;
            *o = if relu { z.max(0.0) } else { z };
        }
    });
    Forward { y: tensor(y, &shape), mean, invstd, var }
}

struct Forward {
    y: FlexTensor,
    mean: Vec<f32>,
    invstd: Vec<f32>,
    var: Vec<f32>,
}

impl TrainNorm for Flex {
    fn train_batch_norm(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        group: usize,
        relu: bool,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let f = normalise(&x, &gamma, &beta, group, relu);
        let groups = f.mean.len();
        (f.y, tensor(f.mean, &[groups]), tensor(f.var, &[groups]))
    }
}

#[derive(Debug)]
struct NormBackward;

/// What the backward pass needs: the input, the output (its sign is the ReLU's mask), the
/// statistics and the scale.
#[derive(Debug, Clone)]
struct NormState {
    x: FlexTensor,
    y: FlexTensor,
    mean: Vec<f32>,
    invstd: Vec<f32>,
    gamma: Vec<f32>,
    group: usize,
    relu: bool,
}

impl Backward<Flex, 3> for NormBackward {
    type State = NormState;

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let st = ops.state;
        let s = Shape::of(&st.x, st.group);
        let shape = st.x.layout().shape().to_vec();
        let (x, y, dy) = (values(&st.x), values(&st.y), values(&dy));
        let plane = s.plane;
        // The gradient at the affine's output: the ReLU passes it where the output is positive.
        let relu = st.relu;
        let dz = move |y: f32, d: f32| if relu && y <= 0.0 { 0.0 } else { d };
        // Plane `p` of the input, the output and the output's gradient.
        let planes = |p: usize| {
            let r = p * plane..(p + 1) * plane;
            (&x[r.clone()], &y[r.clone()], &dy[r])
        };
        // Per statistic: the sums of dz (beta's gradient) and of dz * xhat (gamma's), the
        // latter as invstd * sum(dz * (x - mean)), in f32 runs of 64 summed in f64.
        let sums = s.sums(|p| {
            let g = (p % s.c) / s.group;
            let m = st.mean[g];
            let mut acc = [0.0f64; 2];
            let (xs, ys, ds) = planes(p);
            for ((xc, yc), dc) in xs.chunks(64).zip(ys.chunks(64)).zip(ds.chunks(64)) {
                let (mut a0, mut a1) = (0.0f32, 0.0f32);
                for ((&xv, &yv), &dv) in xc.iter().zip(yc).zip(dc) {
                    let d = dz(yv, dv);
                    a0 += d;
                    a1 += d * (xv - m);
                }
                acc[0] += f64::from(a0);
                acc[1] += f64::from(a1);
            }
            [acc[0], acc[1] * f64::from(st.invstd[g])]
        });
        let groups = s.groups();
        if let Some(node) = node_x {
            let n = s.count();
            let mut dx = vec![0.0f32; x.len()];
            dx.par_chunks_mut(plane).enumerate().for_each(|(p, dst)| {
                let g = (p % s.c) / s.group;
                let (m, inv) = (st.mean[g], st.invstd[g]);
                // dx = gamma * invstd * (dz - mean(dz) - xhat * mean(dz * xhat))
                let scale = st.gamma[g] * inv;
                let (mean_dz, mean_dzx) = ((sums[g][0] / n) as f32, (sums[g][1] / n) as f32);
                let (xs, ys, ds) = planes(p);
                for (o, ((&xv, &yv), &dv)) in dst.iter_mut().zip(xs.iter().zip(ys).zip(ds)) {
                    *o = scale * (dz(yv, dv) - mean_dz - (xv - m) * inv * mean_dzx);
                }
            });
            grads.register::<Flex>(node.id, tensor(dx, &shape));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, tensor(sums.iter().map(|v| v[1] as f32).collect(), &[groups]));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, tensor(sums.iter().map(|v| v[0] as f32).collect(), &[groups]));
        }
    }
}

impl<C: CheckpointStrategy> TrainNorm for Autodiff<Flex, C> {
    fn train_batch_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        group: usize,
        relu: bool,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let prep = NormBackward.prepare::<C>([x.node(), gamma.node(), beta.node()]).compute_bound().stateful();
        let (x, gamma, beta) = (x.into_primitive(), gamma.into_primitive(), beta.into_primitive());
        let Forward { y, mean, invstd, var } = normalise(&x, &gamma, &beta, group, relu);
        let groups = mean.len();
        // The statistics leave the graph as constants.
        let stats = (
            <Self as AutodiffBackend>::from_inner(tensor(mean.clone(), &[groups])),
            <Self as AutodiffBackend>::from_inner(tensor(var, &[groups])),
        );
        let y = match prep {
            OpsKind::Tracked(prep) => {
                let gamma = values(&gamma).into_owned();
                let state = NormState { x, y: y.clone(), mean, invstd, gamma, group, relu };
                prep.finish(state, y)
            }
            OpsKind::UnTracked(prep) => prep.finish(y),
        };
        (y, stats.0, stats.1)
    }
}

/// A training-mode normalisation's output and statistics (`[groups]` each, detached).
#[derive(Debug)]
pub struct Normalised {
    pub y: Tensor<4>,
    pub mean: Tensor<1>,
    pub var: Tensor<1>,
}

/// Training-mode BatchNorm over groups of `group` channels, with affine `gamma`, `beta` (one
/// per group) and an optional ReLU, through [`TrainNorm`] on the Flex backend, as burn tensor
/// operations elsewhere. Same values to rounding.
pub fn batch_norm_train(x: Tensor<4>, gamma: Tensor<1>, beta: Tensor<1>, group: usize, with_relu: bool) -> Normalised {
    if !on_flex_f32(&x) {
        return composed(x, gamma, beta, group, with_relu);
    }
    let (y, mean, var) = <Dispatch as TrainNorm>::train_batch_norm(
        x.into_dispatch(),
        gamma.into_dispatch(),
        beta.into_dispatch(),
        group,
        with_relu,
    );
    Normalised { y: Tensor::from_dispatch(y), mean: Tensor::from_dispatch(mean), var: Tensor::from_dispatch(var) }
}

/// The same normalisation as burn tensor operations (the fallback, and the tests' reference).
pub fn composed(x: Tensor<4>, gamma: Tensor<1>, beta: Tensor<1>, group: usize, with_relu: bool) -> Normalised {
    let [b, c, h, w] = x.dims();
    let groups = c / group;
    let per = group * h * w;
    let g = x.reshape([b, groups, per]);
    let mean = g.clone().mean_dim(2).mean_dim(0); // 1 x groups x 1
    let var = (g.clone() - mean.clone()).powi_scalar(2).mean_dim(2).mean_dim(0);
    let y = (g - mean.clone()) / var.clone().add_scalar(EPS).sqrt() * gamma.reshape([1, groups, 1])
        + beta.reshape([1, groups, 1]);
    let y = y.reshape([b, c, h, w]);
    Normalised {
        y: if with_relu { relu(y) } else { y },
        mean: mean.detach().reshape([groups]),
        var: var.detach().reshape([groups]),
    }
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};

    use super::*;
    use crate::flex::testing::{flat, worst};

    fn pseudo(n: usize, seed: u32, offset: f32) -> Vec<f32> {
        ref_testkit::values::pseudo(n, seed).into_iter().map(|v| v + offset).collect()
    }

    /// Output, statistics and the three gradients equal the same normalisation written as burn
    /// tensor operations, for BatchNorm2d (group 1) and InnerBatchNorm (group 8), with and
    /// without the ReLU.
    #[test]
    fn values_statistics_and_gradients_equal_burns_operations() {
        let device = Device::flex().autodiff();
        for (case, &(c, group, with_relu)) in
            [(6, 1, true), (16, 8, true), (8, 8, false), (5, 1, false)].iter().enumerate()
        {
            let (n, h, w) = (3, 7, 9 + case);
            let seed = 20 * case as u32;
            let groups = c / group;
            let x = Tensor::<4>::from_data(TensorData::new(pseudo(n * c * h * w, seed, 0.3), [n, c, h, w]), &device)
                .require_grad();
            let leaf = |s: u32, o: f32| {
                Tensor::<1>::from_data(TensorData::new(pseudo(groups, s, o), [groups]), &device).require_grad()
            };
            let (gamma, beta) = (leaf(seed + 1, 1.0), leaf(seed + 2, 0.0));
            let ours = batch_norm_train(x.clone(), gamma.clone(), beta.clone(), group, with_relu);
            let theirs = composed(x.clone(), gamma.clone(), beta.clone(), group, with_relu);
            for (what, a, b) in [
                ("output", flat(ours.y.clone()), flat(theirs.y.clone())),
                ("mean", flat(ours.mean.clone()), flat(theirs.mean.clone())),
                ("variance", flat(ours.var.clone()), flat(theirs.var.clone())),
            ] {
                let err = worst(&a, &b);
                assert!(err < 2e-6, "case {case}: {what} off by {err}");
            }
            let r =
                Tensor::<4>::from_data(TensorData::new(pseudo(n * c * h * w, seed + 3, 0.0), [n, c, h, w]), &device);
            let g1 = (ours.y * r.clone()).sum().backward();
            let g2 = (theirs.y * r).sum().backward();
            let dx = |g| flat(x.grad(g).unwrap_or_else(|| panic!("case {case}: no input gradient")));
            let d1 = |t: &Tensor<1>, g| flat(t.grad(g).unwrap_or_else(|| panic!("case {case}: no gradient")));
            for (what, a, b) in [
                ("input", dx(&g1), dx(&g2)),
                ("gamma", d1(&gamma, &g1), d1(&gamma, &g2)),
                ("beta", d1(&beta, &g1), d1(&beta, &g2)),
            ] {
                let err = worst(&a, &b);
                assert!(err < 1e-4, "case {case}: {what} gradient off by {err}");
            }
        }
    }

    /// Constant (untracked) affine parameters, as RoRD-style's BatchNorm has, and the same
    /// result on any thread count.
    #[test]
    fn untracked_affine_and_any_thread_count() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap_or_else(|e| panic!("{e}"));
            pool.install(|| {
                let device = Device::flex().autodiff();
                let x =
                    Tensor::<4>::from_data(TensorData::new(pseudo(2 * 4 * 33 * 35, 5, 0.1), [2, 4, 33, 35]), &device)
                        .require_grad();
                let out = batch_norm_train(x.clone(), Tensor::ones([4], &device), Tensor::zeros([4], &device), 1, true);
                let g = out.y.clone().powi_scalar(2).sum().backward();
                (flat(out.y), flat(x.grad(&g).unwrap_or_else(|| panic!("no gradient"))))
            })
        };
        assert_eq!(run(1), run(3));
    }
}
