//! R2D2 (Revaud et al. 2019, naver/r2d2 `nets/patchnet.py`): `Quad_L2Net_ConfCFS` and its
//! `mchan` and `Fast_` variants, rebuilt layer by layer from the checkpoint's `net` string.

use ref_features::RgbImage;
use ref_weights::{Checkpoint, Value};

use crate::Error;
use crate::dense::Dense;
use crate::detect::{ConfidenceNet, DenseOutput};
use crate::heads::{Head, confidences, l2_normalize};
use crate::layers::{ConvBlock, Pool, head, run_blocks};
use crate::load::Loader;
use crate::resize::bilinear;

/// ImageNet normalisation (torchvision `Normalize`, RGB order).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// `ToTensor()` then `Normalize(mean, std)`: `(p / 255 - mean) / std` in float32.
pub fn imagenet_input(image: &RgbImage) -> Dense {
    let (h, w) = (image.height as usize, image.width as usize);
    let mut d = Dense::zeros(3, h, w);
    for (i, p) in image.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            d.data[c * h * w + i] = (p[c] as f32 / 255.0 - IMAGENET_MEAN[c]) / IMAGENET_STD[c];
        }
    }
    d
}

/// Which R2D2 network a checkpoint holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct R2d2Arch {
    /// `Quad_L2Net_ConfCFS` (false) or `Fast_Quad_L2Net_ConfCFS` (true).
    pub fast: bool,
    /// Channel multiplier (4 by default; 6 for `r2d2_WASF_N8_big`).
    pub mchan: usize,
    /// Descriptor dimension (128).
    pub dim: usize,
    /// ReLU after the 2x2 convolutions (false by default).
    pub relu22: bool,
}

impl R2d2Arch {
    /// Parses the `net` string stored in R2D2 checkpoints, e.g. `Quad_L2Net_ConfCFS()` or
    /// `Quad_L2Net_ConfCFS(mchan=6)`.
    pub fn parse(net: &str) -> Result<Self, String> {
        let net = net.trim();
        let (name, args) = net.split_once('(').ok_or_else(|| format!("`{net}` is not a constructor call"))?;
        let args = args.strip_suffix(')').ok_or_else(|| format!("`{net}`: missing `)`"))?;
        let fast = match name.trim() {
            "Quad_L2Net_ConfCFS" => false,
            "Fast_Quad_L2Net_ConfCFS" => true,
            other => return Err(format!("network `{other}` is not an R2D2 network this build knows")),
        };
        let mut arch = R2d2Arch { fast, mchan: 4, dim: 128, relu22: false };
        for kv in args.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (k, v) = kv.split_once('=').ok_or_else(|| format!("`{net}`: positional argument `{kv}`"))?;
            let (k, v) = (k.trim(), v.trim());
            let int = || v.parse::<usize>().map_err(|_| format!("`{net}`: `{k}` must be an integer"));
            match k {
                "mchan" => arch.mchan = int()?,
                "dim" => arch.dim = int()?,
                "relu22" => arch.relu22 = v == "True",
                other => return Err(format!("`{net}`: argument `{other}` is not supported")),
            }
        }
        Ok(arch)
    }

    /// The `net` string for this architecture.
    pub fn net_string(&self) -> String {
        let name = if self.fast { "Fast_Quad_L2Net_ConfCFS" } else { "Quad_L2Net_ConfCFS" };
        let mut args = Vec::new();
        if self.mchan != 4 {
            args.push(format!("mchan={}", self.mchan));
        }
        if self.dim != 128 {
            args.push(format!("dim={}", self.dim));
        }
        if self.relu22 {
            args.push("relu22=True".into());
        }
        format!("{name}({})", args.join(", "))
    }

    /// The layers as `PatchNet._add_conv` builds them: (ops index, in, out, kernel, dilation,
    /// padding, bn, relu, pool).
    pub fn layers(&self) -> Vec<LayerSpec> {
        let m = self.mchan;
        // (out, k, stride, bn, relu, k_pool)
        let mut plan: Vec<(usize, usize, usize, bool, bool, usize)> = if self.fast {
            vec![
                (8 * m, 3, 1, true, true, 1),
                (8 * m, 3, 1, true, true, 1),
                (16 * m, 3, 1, true, true, 2),
                (16 * m, 3, 1, true, true, 1),
                (32 * m, 3, 2, true, true, 1),
                (32 * m, 3, 1, true, true, 1),
            ]
        } else {
            vec![
                (8 * m, 3, 1, true, true, 1),
                (8 * m, 3, 1, true, true, 1),
                (16 * m, 3, 2, true, true, 1),
                (16 * m, 3, 1, true, true, 1),
                (32 * m, 3, 2, true, true, 1),
                (32 * m, 3, 1, true, true, 1),
            ]
        };
        plan.push((32 * m, 2, 2, true, self.relu22, 1));
        plan.push((32 * m, 2, 2, true, self.relu22, 1));
        plan.push((self.dim, 2, 2, false, false, 1));
        let (mut dilation, mut index, mut cur) = (1usize, 0usize, 3usize);
        let mut out = Vec::new();
        for (o, k, stride, bn, relu, k_pool) in plan {
            let d = dilation;
            dilation *= stride;
            out.push(LayerSpec {
                index,
                cin: cur,
                cout: o,
                kernel: k,
                dilation: d,
                padding: ((k - 1) * d) / 2,
                bn,
                relu,
                max_pool: k_pool,
            });
            index += 1 + usize::from(bn) + usize::from(relu) + usize::from(k_pool > 1);
            cur = o;
        }
        out
    }
}

/// One convolution of an R2D2 network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerSpec {
    pub index: usize,
    pub cin: usize,
    pub cout: usize,
    pub kernel: usize,
    pub dilation: usize,
    pub padding: usize,
    pub bn: bool,
    pub relu: bool,
    pub max_pool: usize,
}

/// An R2D2 network ready for inference.
#[derive(Debug)]
pub struct R2d2Net {
    pub arch: R2d2Arch,
    blocks: Vec<ConvBlock>,
    clf: Head,
    sal: Head,
}

impl R2d2Net {
    /// Runs the convolutions in `precision` (the 1x1 heads stay fp32).
    ///
    /// # Errors
    /// bf16 on a CPU without AVX-512 BF16.
    pub fn set_precision(&mut self, precision: crate::conv::Precision) -> Result<(), Error> {
        crate::layers::set_precision(&mut self.blocks, precision)?;
        Ok(())
    }

    /// Builds the network from an official checkpoint (`{'net': ..., 'state_dict': ...}`, keys
    /// with or without `module.`) or from a safetensors file with a `net` metadata entry.
    pub fn from_checkpoint(ck: &Checkpoint) -> Result<Self, Error> {
        let ck = ck.clone().strip_prefix("module.");
        let l = Loader::new(&ck, "r2d2");
        let net = match ck.extra.get("net") {
            Some(Value::Str(s)) => s.clone(),
            _ if l.has("ops.0.weight") && l.has("clf.weight") => {
                return Err(l.wrong("it has R2D2 tensors but no `net` entry naming the architecture"));
            }
            _ => return Err(l.wrong("no `net` entry and no `ops.*`, `clf` and `sal` tensors")),
        };
        let arch = R2d2Arch::parse(&net).map_err(|e| l.wrong(e))?;
        let mut blocks = Vec::new();
        for s in arch.layers() {
            let p = format!("ops.{}", s.index);
            let weight = l.tensor4(&format!("{p}.weight"), Some([s.cout, s.cin, s.kernel, s.kernel]))?;
            let bias = Some(l.vector(&format!("{p}.bias"), s.cout)?);
            let bn = if s.bn { Some(l.batch_norm(&format!("ops.{}", s.index + 1), s.cout)?) } else { None };
            let pool = (s.max_pool > 1).then_some(Pool::Max(s.max_pool));
            blocks.push(ConvBlock::new(weight, bias, s.padding, s.dilation, bn, s.relu, pool)?);
        }
        let clf = head(l.tensor4("clf.weight", Some([2, arch.dim, 1, 1]))?, l.vector("clf.bias", 2)?)?;
        let sal = head(l.tensor4("sal.weight", Some([1, arch.dim, 1, 1]))?, l.vector("sal.bias", 1)?)?;
        Ok(R2d2Net { arch, blocks, clf, sal })
    }

    /// The raw (un-normalised) descriptor map of the last convolution.
    fn trunk(&self, input: &Dense) -> Result<Dense, Error> {
        let x = run_blocks(&self.blocks, input)?;
        if !self.arch.fast {
            return Ok(x);
        }
        // `F.interpolate(scale_factor=2, mode='bilinear', align_corners=False)`.
        Ok(bilinear(&x, x.h * 2, x.w * 2, false))
    }
}

impl ConfidenceNet for R2d2Net {
    fn preprocess(&self, image: &RgbImage) -> Dense {
        imagenet_input(image)
    }

    fn forward(&self, input: &Dense) -> Result<DenseOutput, Error> {
        let x = self.trunk(input)?;
        let [reliability, repeatability] = confidences(&x, [&self.clf, &self.sal]);
        Ok(DenseOutput { descriptors: l2_normalize(&x), reliability, repeatability })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_follow_patchnet() {
        let q = R2d2Arch::parse("Quad_L2Net_ConfCFS()").unwrap_or_else(|e| panic!("{e}"));
        let got: Vec<(usize, usize, usize, usize)> =
            q.layers().iter().map(|l| (l.index, l.kernel, l.dilation, l.padding)).collect();
        assert_eq!(
            got,
            vec![
                (0, 3, 1, 1),
                (3, 3, 1, 1),
                (6, 3, 1, 1),
                (9, 3, 2, 2),
                (12, 3, 2, 2),
                (15, 3, 4, 4),
                (18, 2, 4, 2),
                (20, 2, 8, 4),
                (22, 2, 16, 8)
            ]
        );
        let f = R2d2Arch::parse("Fast_Quad_L2Net_ConfCFS()").unwrap_or_else(|e| panic!("{e}"));
        let got: Vec<(usize, usize, usize)> = f.layers().iter().map(|l| (l.index, l.dilation, l.max_pool)).collect();
        assert_eq!(
            got,
            vec![
                (0, 1, 1),
                (3, 1, 1),
                (6, 1, 2),
                (10, 1, 1),
                (13, 1, 1),
                (16, 2, 1),
                (19, 2, 1),
                (21, 4, 1),
                (23, 8, 1)
            ]
        );
        let big = R2d2Arch::parse("Quad_L2Net_ConfCFS(mchan=6)").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(big.layers()[0].cout, 48);
        assert_eq!(big.net_string(), "Quad_L2Net_ConfCFS(mchan=6)");
        assert!(R2d2Arch::parse("D2Net()").is_err());
    }
}
