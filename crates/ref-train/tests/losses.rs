//! R2D2's losses against PyTorch: values and gradients of the reliability (AP), cosim and
//! peaky terms on closed-form inputs, compared with `tests/fixtures/r2d2_loss.json`, written by
//! `bench/loss_reference.py` from a transcription of naver/r2d2's loss code. Tolerances:
//! loss values to 2e-5 absolute; gradient norms and projections to 1e-3 relative (float32
//! sums over 40 000 entries in another order); single entries to 1e-4 relative of the norm.

use burn::tensor::{Device, Tensor, TensorData};
use rand_pcg::Pcg64Mcg;
use ref_train::loss::{LossConfig, Outputs, SamplerConfig, r2d2_loss};
use serde_json::Value;

const B: usize = 2;
const C: usize = 8;
const H: usize = 48;
const W: usize = 52;

fn field(n: [usize; 4], f: impl Fn(f64, f64, f64, f64) -> f64) -> Vec<f32> {
    let mut v = Vec::with_capacity(n.iter().product());
    for b in 0..n[0] {
        for c in 0..n[1] {
            for y in 0..n[2] {
                for x in 0..n[3] {
                    v.push(f(b as f64, c as f64, y as f64, x as f64) as f32);
                }
            }
        }
    }
    v
}

struct Inputs {
    maps: Vec<(&'static str, [usize; 4], Vec<f32>)>,
    flows: Vec<Vec<[f32; 2]>>,
}

fn inputs() -> Inputs {
    let d = [B, C, H, W];
    let one = [B, 1, H, W];
    let maps = vec![
        (
            "desc1",
            d,
            field(d, |b, c, y, x| (0.37 * x + 0.23 * y + 1.1 * c + 0.5 * b).sin() + 0.3 * (0.011 * x * y + c).cos()),
        ),
        (
            "desc2",
            d,
            field(d, |b, c, y, x| {
                (0.37 * (x - 2.3) + 0.23 * (y + 1.7) + 1.1 * c + 0.5 * b).sin()
                    + 0.3 * (0.011 * (x - 2.3) * (y + 1.7) + c).cos()
                    + 0.1 * (1.3 * x + 0.7 * y + c).sin()
            }),
        ),
        ("rel1", one, field(one, |b, _, y, x| 0.5 + 0.4 * (0.21 * x + 0.17 * y + b).sin())),
        ("rel2", one, field(one, |b, _, y, x| 0.5 + 0.4 * (0.19 * x - 0.13 * y + 2.0 * b).cos())),
        ("rep1", one, field(one, |b, _, y, x| 0.5 + 0.45 * (0.31 * x - 0.19 * y + 0.7 * b).sin() * (0.13 * y).cos())),
        (
            "rep2",
            one,
            field(one, |b, _, y, x| 0.5 + 0.45 * (0.29 * x + 0.23 * y - 0.4 * b).cos() * (0.17 * x + 1.0).sin()),
        ),
    ];
    let mut flows = Vec::new();
    for b in 0..B {
        let (dx, dy) = if b == 0 { (2.3, -1.7) } else { (9.6, 4.2) };
        let mut f = Vec::with_capacity(H * W);
        for y in 0..H {
            for x in 0..W {
                let (xf, yf) = (x as f64, y as f64);
                let nan = (b == 1 && (30..34).contains(&y)) || (b == 0 && y == 20 && x == 20);
                f.push(if nan {
                    [f32::NAN; 2]
                } else {
                    [(xf + dx + 0.05 * (yf - 24.0)) as f32, (yf + dy + 0.03 * (xf - 26.0)) as f32]
                });
            }
        }
        flows.push(f);
    }
    Inputs { maps, flows }
}

fn fixture() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/r2d2_loss.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}")))
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn losses_and_gradients_match_pytorch() {
    let fx = fixture();
    let device = Device::flex().autodiff();
    let inp = inputs();
    let leaves: Vec<Tensor<4>> = inp
        .maps
        .iter()
        .map(|(_, shape, v)| Tensor::<4>::from_data(TensorData::new(v.clone(), *shape), &device).require_grad())
        .collect();
    let normalise = |t: &Tensor<4>| t.clone() / t.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
    let o1 = Outputs {
        descriptors: normalise(&leaves[0]),
        reliability: leaves[2].clone(),
        repeatability: leaves[4].clone(),
    };
    let o2 = Outputs {
        descriptors: normalise(&leaves[1]),
        reliability: leaves[3].clone(),
        repeatability: leaves[5].clone(),
    };
    let config = LossConfig {
        sampler: SamplerConfig { subq: 4, subd_neg: 8, ..SamplerConfig::default() },
        ..LossConfig::default()
    };
    let flows: Vec<&[[f32; 2]]> = inp.flows.iter().map(Vec::as_slice).collect();
    let mut rng = Pcg64Mcg::new(1);
    let terms = r2d2_loss(&o1, &o2, &flows, &config, &mut rng);
    let value = |t: &Tensor<1>| {
        f64::from(t.clone().into_data().try_into_vec_as::<f32>().unwrap_or_else(|e| panic!("{e:?}"))[0])
    };
    for (name, got) in [
        ("reliability", value(&terms.reliability)),
        ("cosim", value(&terms.cosim)),
        ("peaky", value(&terms.peaky)),
        ("total", value(&terms.total)),
    ] {
        let want = num(&fx[name]);
        assert!((got - want).abs() <= 2e-5, "{name}: {got} vs PyTorch {want}");
    }
    let grads = terms.total.backward();
    for ((name, shape, _), leaf) in inp.maps.iter().zip(&leaves) {
        let g: Vec<f32> = leaf
            .grad(&grads)
            .unwrap_or_else(|| panic!("{name}: no gradient"))
            .into_data()
            .try_into_vec_as::<f32>()
            .unwrap_or_else(|e| panic!("{e:?}"));
        assert_eq!(g.len(), shape.iter().product::<usize>());
        let want = &fx["grads"][*name];
        let norm = g.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
        let wnorm = num(&want["norm"]);
        assert!((norm - wnorm).abs() <= 1e-3 * wnorm, "{name}: gradient norm {norm} vs PyTorch {wnorm}");
        for (k, wd) in want["dots"].as_array().unwrap_or_else(|| panic!("dots")).iter().enumerate() {
            let dot: f64 = g
                .iter()
                .enumerate()
                .map(|(i, v)| f64::from(*v) * f64::from((0.7 * i as f64 + k as f64).sin() as f32))
                .sum();
            assert!((dot - num(wd)).abs() <= 1e-3 * wnorm, "{name}: projection {k} {dot} vs PyTorch {}", num(wd));
        }
        for e in want["entries"].as_array().unwrap_or_else(|| panic!("entries")) {
            let (i, v) = (e[0].as_u64().unwrap_or_else(|| panic!("index")) as usize, num(&e[1]));
            assert!((f64::from(g[i]) - v).abs() <= 1e-4 * wnorm.max(1e-6), "{name}[{i}]: {} vs PyTorch {v}", g[i]);
        }
    }
}

/// The test can fail: R2D2's AP with one positive is exactly 1 when the positive outranks all
/// negatives by more than a bin, whatever their values.
#[test]
fn ap_is_one_for_a_well_separated_positive() {
    let device = Device::flex();
    let x = Tensor::<2>::from_data(TensorData::new(vec![0.95f32, 0.1, 0.3, -0.2, 0.5], [1, 5]), &device);
    let ap = ref_train::loss::ap_first_positive(x, 20)
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    assert!((ap[0] - 1.0).abs() < 1e-6, "{ap:?}");
    let x = Tensor::<2>::from_data(TensorData::new(vec![0.1f32, 0.95, 0.3], [1, 3]), &device);
    let ap = ref_train::loss::ap_first_positive(x, 20)
        .into_data()
        .try_into_vec_as::<f32>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    assert!(ap[0] < 0.6, "a positive ranked below a negative keeps AP well under 1: {ap:?}");
}
