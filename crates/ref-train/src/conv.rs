//! The training graph's convolution: `ref_nets::conv`'s batch forward and its two gradients as
//! one operation of burn's autodiff graph.
//!
//! burn 0.22's CPU backend computes a convolution's backward pass through `conv_transpose2d`
//! and a second convolution, lowered through 3-D convolutions with image-sized temporaries:
//! measured on ReF's last layer at 45 GFLOP/s, against 87 forward, which made a training step
//! 2.2-2.7x slower than PyTorch's (docs/benchmarks.md). Here the forward is the inference
//! network's own convolution (a `gemm` product per filter tap over a zero-padded copy of each
//! image), the input gradient is the same convolution with the transposed, flipped filter, and
//! the weight gradient is one product per image and tap summed in image order; all three are
//! independent of the thread count (`ref_nets::conv` tests them against their definitions).
//!
//! The operation is a burn backend extension ([`TrainConv`]) implemented for the Flex CPU
//! backend and for autodiff over it; [`conv2d`] is the tensor-level call, with burn's own
//! `conv2d` as the fallback for any form this one does not take (strides, groups, non-square
//! kernels, padding beyond the kernel's reach) and for other backends.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::tensor::Tensor;
use burn::tensor::ops::ConvOptions;
use ref_nets::conv::{BatchConv, batch_forward, batch_input_gradient, batch_weight_gradient};

use crate::flex::{on_flex_f32, tensor, values};

/// A stride-1, ungrouped, square-kernel convolution with bias, differentiable.
#[backend_extension(Flex, Autodiff)]
pub trait TrainConv: Backend {
    /// `conv(x) + bias` for `x` of `N x C x H x W`, `weight` of `O x C x k x k`, `bias` of `O`.
    fn train_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        padding: usize,
        dilation: usize,
    ) -> FloatTensor<Self>;
}

fn dims<const D: usize>(x: &FlexTensor) -> [usize; D] {
    let shape = x.layout().shape();
    std::array::from_fn(|i| shape[i])
}

/// The convolution's shape from its operands.
fn shape(x: &FlexTensor, weight: &FlexTensor, padding: usize, dilation: usize) -> BatchConv {
    let [n, cin, h, w] = dims::<4>(x);
    let [cout, _, kernel, _] = dims::<4>(weight);
    BatchConv { n, cin, cout, h, w, kernel, padding, dilation }
}

/// Whether [`TrainConv`] takes this convolution (on an f32 Flex tensor): stride 1, one group, a square kernel, a
/// padding within the kernel's reach and a non-empty output.
fn supported(x: &[usize; 4], weight: &[usize; 4], options: &ConvOptions<2>) -> bool {
    let [_, cin, h, w] = *x;
    let [cout, wcin, kh, kw] = *weight;
    let [(pt, pb), (pl, pr)] = options.padding;
    let ph = pt;
    let [dh, dw] = options.dilation;
    let span = dh * kh.saturating_sub(1);
    options.stride == [1, 1]
        && options.groups == 1
        && kh == kw
        && kh > 0
        && [pb, pl, pr] == [ph; 3]
        && dh == dw
        && dh > 0
        && wcin == cin
        && cout > 0
        && ph <= span
        && h + 2 * ph > span
        && w + 2 * ph > span
}

impl TrainConv for Flex {
    fn train_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        padding: usize,
        dilation: usize,
    ) -> FlexTensor {
        let s = shape(&x, &weight, padding, dilation);
        let (oh, ow) = s.out_size();
        let y = batch_forward(&s, &values(&x), &values(&weight), Some(&values(&bias)))
            .unwrap_or_else(|e| panic!("train_conv2d: {e} (the caller checks the shapes)"));
        tensor(y, &[s.n, s.cout, oh, ow])
    }
}

#[derive(Debug)]
struct ConvBackward;

impl Backward<Flex, 3> for ConvBackward {
    type State = (FlexTensor, FlexTensor, BatchConv);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_w, node_b] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node);
        let (x, weight, s) = ops.state;
        let dy = values(&dy);
        if let Some(node) = node_x {
            let dx = batch_input_gradient(&s, &dy, &values(&weight))
                .unwrap_or_else(|e| panic!("train_conv2d backward: {e}"));
            grads.register::<Flex>(node.id, tensor(dx, &[s.n, s.cin, s.h, s.w]));
        }
        if node_w.is_some() || node_b.is_some() {
            let (dw, db) =
                batch_weight_gradient(&s, &values(&x), &dy).unwrap_or_else(|e| panic!("train_conv2d backward: {e}"));
            if let Some(node) = node_w {
                grads.register::<Flex>(node.id, tensor(dw, &[s.cout, s.cin, s.kernel, s.kernel]));
            }
            if let Some(node) = node_b {
                grads.register::<Flex>(node.id, tensor(db, &[s.cout]));
            }
        }
    }
}

impl<C: CheckpointStrategy> TrainConv for Autodiff<Flex, C> {
    fn train_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        padding: usize,
        dilation: usize,
    ) -> FloatTensor<Self> {
        match ConvBackward.prepare::<C>([x.node(), weight.node(), bias.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (x, weight) = (x.into_primitive(), weight.into_primitive());
                let s = shape(&x, &weight, padding, dilation);
                let y = Flex::train_conv2d(x.clone(), weight.clone(), bias.into_primitive(), padding, dilation);
                prep.finish((x, weight, s), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::train_conv2d(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                padding,
                dilation,
            )),
        }
    }
}

/// `conv2d(x, weight, bias, options)` through [`TrainConv`] when it takes the form, else
/// burn's `conv2d`. Same values to rounding (the summation order differs).
pub fn conv2d(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, options: ConvOptions<2>) -> Tensor<4> {
    if !on_flex_f32(&x) || !supported(&x.dims(), &weight.dims(), &options) {
        return burn::tensor::module::conv2d(x, weight, Some(bias), options);
    }
    let [(padding, _), _] = options.padding;
    let [dilation, _] = options.dilation;
    Tensor::from_dispatch(<Dispatch as TrainConv>::train_conv2d(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        padding,
        dilation,
    ))
}

#[cfg(test)]
mod tests {
    use burn::tensor::{Device, Tensor, TensorData};
    use ref_testkit::values::pseudo;

    use super::*;
    use crate::flex::testing::{flat, worst};

    /// Forward values and all three gradients agree with burn's own convolution, on the forms
    /// training uses (3 input channels, dilations 1 to 4, 1x1 heads) and a stride-2 form that
    /// falls back to burn's.
    #[test]
    fn values_and_gradients_equal_burns_convolution() {
        let device = Device::flex().autodiff();
        for (case, &(cin, cout, k, p, d, stride)) in
            [(3, 8, 3, 1, 1, 1), (8, 16, 3, 2, 2, 1), (6, 4, 3, 4, 4, 1), (16, 2, 1, 0, 1, 1), (4, 5, 3, 1, 1, 2)]
                .iter()
                .enumerate()
        {
            let seed = 10 * case as u32;
            let leaf = |v: Vec<f32>, shape: Vec<usize>| {
                Tensor::<4>::from_data(TensorData::new(v, shape), &device).require_grad()
            };
            let (n, h, w) = (2, 9 + case, 13);
            let x = leaf(pseudo(n * cin * h * w, seed), vec![n, cin, h, w]);
            let wt = leaf(pseudo(cout * cin * k * k, seed + 1), vec![cout, cin, k, k]);
            let b = Tensor::<1>::from_data(TensorData::new(pseudo(cout, seed + 2), [cout]), &device).require_grad();
            let opts = ConvOptions::new([stride, stride], [p, p], [d, d], 1);
            assert_eq!(supported(&x.dims(), &wt.dims(), &opts), stride == 1, "case {case}: which path");
            let ours = conv2d(x.clone(), wt.clone(), b.clone(), opts.clone());
            let theirs = burn::tensor::module::conv2d(x.clone(), wt.clone(), Some(b.clone()), opts);
            assert_eq!(ours.dims(), theirs.dims(), "case {case}");
            // A fixed random weighting of the output, so that the output gradient is not uniform.
            let r = Tensor::<4>::from_data(
                TensorData::new(pseudo(ours.dims().iter().product(), seed + 3), ours.dims().to_vec()),
                &device,
            );
            let err = worst(&flat(ours.clone()), &flat(theirs.clone()));
            assert!(err < 1e-5, "case {case}: values off by {err}");
            let g1 = (ours * r.clone()).sum().backward();
            let g2 = (theirs * r).sum().backward();
            let grad4 = |t: &Tensor<4>, g| flat(t.grad(g).unwrap_or_else(|| panic!("case {case}: no gradient")));
            let grad1 = |t: &Tensor<1>, g| flat(t.grad(g).unwrap_or_else(|| panic!("case {case}: no gradient")));
            for (what, a, b) in [
                ("input", grad4(&x, &g1), grad4(&x, &g2)),
                ("weight", grad4(&wt, &g1), grad4(&wt, &g2)),
                ("bias", grad1(&b, &g1), grad1(&b, &g2)),
            ] {
                let err = worst(&a, &b);
                assert!(err < 1e-5, "case {case}: {what} gradient off by {err}");
            }
        }
    }

    /// The operation also runs without autodiff (evaluation-mode forwards).
    #[test]
    fn runs_without_autodiff() {
        let device = Device::flex();
        let x = Tensor::<4>::from_data(TensorData::new(pseudo(2 * 3 * 8 * 8, 1), [2, 3, 8, 8]), &device);
        let w = Tensor::<4>::from_data(TensorData::new(pseudo(4 * 3 * 9, 2), [4, 3, 3, 3]), &device);
        let b = Tensor::<1>::from_data(TensorData::new(pseudo(4, 3), [4]), &device);
        let opts = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
        let ours = flat(conv2d(x.clone(), w.clone(), b.clone(), opts.clone()));
        let theirs = flat(burn::tensor::module::conv2d(x, w, Some(b), opts));
        assert!(worst(&ours, &theirs) < 1e-5);
    }
}
