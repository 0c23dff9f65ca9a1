//! Times the parts of one training step (forward, each loss, backward) on the first batch of
//! the training stream.
//!
//! `step_probe ARCH [--rounds N] [--dump DIR]`: `--dump` also writes that batch's pairs to
//! `DIR` (`write_pairs`: PNGs and `.flow.npy`), the input of the PyTorch peer
//! `bench/train_step_peer.py`.
use std::time::Instant;

use burn::tensor::{Device, Tensor, TensorData};
use rand_pcg::Pcg64Mcg;
use ref_train::data::{PairSource, write_pairs};
use ref_train::loss::{LossConfig, Outputs, cosim_loss, peaky_loss, reliability_loss};
use ref_train::model::{Model, normalise_into};
use ref_train::train::TrainConfig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // As `Trainer::run` does; `--default-malloc` measures without it.
    if !args.iter().any(|a| a == "--default-malloc") {
        ref_train::memory::keep_freed_memory();
    }
    let arch = args.first().cloned().unwrap_or_else(|| "ref".into());
    let flag = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let rounds: usize = flag("--rounds").map_or(Ok(2), |r| r.parse())?;
    let cfg = TrainConfig::recipe(&arch).ok_or("arch")?;
    let src = PairSource::new(cfg.data.clone(), 1)?;
    if let Some(dir) = flag("--dump") {
        write_pairs(&src, std::path::Path::new(&dir), cfg.batch as u64, cfg.batch)?;
    }
    let mut steps = Vec::new();
    let model = Model::new(cfg.arch.clone(), 1)?;
    let device = Device::flex().autodiff();
    let pairs: Vec<_> = (0..cfg.batch as u64).map(|i| src.pair(i)).collect::<Result<_, _>>()?;
    let (w, h) = (pairs[0].a.width as usize, pairs[0].a.height as usize);
    for round in 0..rounds.max(1) {
        let mut input = Vec::new();
        for p in &pairs {
            normalise_into(&p.a.data, &mut input, w * h);
        }
        for p in &pairs {
            normalise_into(&p.b.data, &mut input, w * h);
        }
        let b = pairs.len();
        let x = Tensor::<4>::from_data(TensorData::new(input, [2 * b, 3, h, w]), &device);
        let t = Instant::now();
        let leaves = model.leaves(&device);
        let (out, _) = model.forward(&leaves, x, true);
        let _ = out.descriptors.clone().sum().into_scalar::<f32>();
        let tf = t.elapsed().as_secs_f64();
        let s = |t: &Tensor<4>, i: usize| t.clone().narrow(0, i * b, b);
        let o1 = Outputs {
            descriptors: s(&out.descriptors, 0),
            reliability: s(&out.reliability, 0),
            repeatability: s(&out.repeatability, 0),
        };
        let o2 = Outputs {
            descriptors: s(&out.descriptors, 1),
            reliability: s(&out.reliability, 1),
            repeatability: s(&out.repeatability, 1),
        };
        let flows: Vec<&[[f32; 2]]> = pairs.iter().map(|p| p.flow.as_slice()).collect();
        let t = Instant::now();
        let r = reliability_loss(&o1, &o2, &flows, &LossConfig::default(), &mut Pcg64Mcg::new(1));
        let _ = r.clone().into_scalar::<f32>();
        let tr = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let c = cosim_loss(&o1.repeatability, &o2.repeatability, &flows, 16);
        let _ = c.clone().into_scalar::<f32>();
        let tc = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let p = peaky_loss(&o1.repeatability, &o2.repeatability, 16);
        let _ = p.clone().into_scalar::<f32>();
        let tp = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let g = (r + c + p).backward();
        let n: usize = leaves.iter().filter(|l| l.grad(&g).is_some()).count();
        let tb = t.elapsed().as_secs_f64();
        println!(
            "{arch} round {round}: forward {tf:.2} s, ap {tr:.2} s, cosim {tc:.2} s, peaky {tp:.2} s, backward {tb:.2} s ({n} grads)"
        );
        if round > 0 || rounds == 1 {
            steps.push(tf + tr + tc + tp + tb);
        }
    }
    steps.sort_by(f64::total_cmp);
    if let Some(m) = steps.get(steps.len() / 2) {
        println!("{arch}: forward + losses + backward, median of {} rounds after the first: {m:.2} s", steps.len());
    }
    Ok(())
}
