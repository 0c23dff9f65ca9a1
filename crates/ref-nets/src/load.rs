//! Reading network tensors out of a checkpoint with shape checks that name the file and key.

use std::path::Path;

use ref_weights::Checkpoint;

use crate::Error;
use crate::layers::{BatchNorm, Weight};

/// A view of a checkpoint for one network.
pub(crate) struct Loader<'a> {
    pub ck: &'a Checkpoint,
    pub method: &'static str,
}

impl<'a> Loader<'a> {
    pub fn new(ck: &'a Checkpoint, method: &'static str) -> Self {
        Loader { ck, method }
    }

    pub fn path(&self) -> &Path {
        &self.ck.path
    }

    pub fn wrong(&self, reason: impl Into<String>) -> Error {
        Error::WrongCheckpoint { path: self.ck.path.clone(), method: self.method.into(), reason: reason.into() }
    }

    pub fn has(&self, key: &str) -> bool {
        self.ck.get(key).is_some()
    }

    /// The values and shape of `key`; when `expected` is given, the shape must equal it.
    pub fn raw(&self, key: &str, expected: Option<&[usize]>) -> Result<(Vec<f32>, Vec<usize>), Error> {
        let t = self.ck.get(key).ok_or_else(|| {
            let near: Vec<&str> =
                self.ck.names().filter(|n| n.ends_with(key.rsplit('.').next().unwrap_or(key))).take(4).collect();
            self.wrong(format!("no tensor `{key}` (tensors like it: {near:?})"))
        })?;
        if let Some(e) = expected
            && t.shape.as_slice() != e
        {
            return Err(Error::Shape {
                path: self.ck.path.clone(),
                method: self.method.into(),
                key: key.into(),
                expected: e.to_vec(),
                found: t.shape.clone(),
            });
        }
        Ok((t.to_f32()?, t.shape.clone()))
    }

    pub fn tensor4(&self, key: &str, expected: Option<[usize; 4]>) -> Result<Weight, Error> {
        let (v, s) = self.raw(key, expected.as_ref().map(|e| e.as_slice()))?;
        if s.len() != 4 {
            return Err(Error::Shape {
                path: self.ck.path.clone(),
                method: self.method.into(),
                key: key.into(),
                expected: vec![0; 4],
                found: s,
            });
        }
        Ok(Weight { dims: [s[0], s[1], s[2], s[3]], data: v })
    }

    /// The values of the 1-D tensor `key`, which must hold `len` of them.
    pub fn vector(&self, key: &str, len: usize) -> Result<Vec<f32>, Error> {
        Ok(self.raw(key, Some(&[len]))?.0)
    }

    /// A BatchNorm from `prefix.{running_mean,running_var}` and, if present (affine),
    /// `prefix.{weight,bias}`.
    pub fn batch_norm(&self, prefix: &str, channels: usize) -> Result<BatchNorm, Error> {
        let mean = self.vector(&format!("{prefix}.running_mean"), channels)?;
        let var = self.vector(&format!("{prefix}.running_var"), channels)?;
        let (gamma, beta) = if self.has(&format!("{prefix}.weight")) {
            (self.vector(&format!("{prefix}.weight"), channels)?, self.vector(&format!("{prefix}.bias"), channels)?)
        } else {
            (vec![1.0; channels], vec![0.0; channels])
        };
        Ok(BatchNorm { gamma, beta, mean, var, eps: 1e-5 })
    }
}
