//! Saving and loading a [`super::Network`] as safetensors (readable from Python with
//! `safetensors.numpy.load_file`). The architecture is stored in the metadata as JSON
//! (`architecture`); files that have only `sizes` and `dropout` (dense networks saved before
//! torsos existed) still load.

use super::{Architecture, Network};
use anyhow::{bail, Context};
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::Path;

impl Network {
    /// Write the parameters to `path` (safetensors; the [`Architecture`] in the metadata).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let params = self.named_parameters();
        let bytes: Vec<Vec<u8>> = params
            .iter()
            .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
            .collect();
        let views = params
            .iter()
            .zip(&bytes)
            .map(|((name, shape, _), b)| {
                Ok((name.clone(), TensorView::new(Dtype::F32, shape.clone(), b)?))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let meta = HashMap::from([(
            "architecture".to_string(),
            serde_json::to_string(self.architecture())?,
        )]);
        safetensors::serialize_to_file(views, &Some(meta), path)
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Read a network written by [`Network::save`]; `seed` seeds its dropout generator.
    pub fn load(path: &Path, seed: u64) -> anyhow::Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
            .with_context(|| format!("{}: not a safetensors file", path.display()))?;
        let st = safetensors::SafeTensors::deserialize(&bytes)?;
        let meta = header.metadata().clone().unwrap_or_default();
        let arch: Architecture = match meta.get("architecture") {
            Some(json) => serde_json::from_str(json)
                .with_context(|| format!("{}: bad `architecture` metadata", path.display()))?,
            None => {
                let sizes: Vec<usize> = serde_json::from_str(
                    meta.get("sizes")
                        .context("checkpoint has no `architecture` metadata")?,
                )?;
                let dropout: f32 = meta
                    .get("dropout")
                    .context("checkpoint has no `dropout` metadata")?
                    .parse()?;
                Architecture::mlp(&sizes, dropout)
            }
        };
        let mut mlp = Network::build(&arch, seed)
            .map_err(|e| anyhow::anyhow!("{}: impossible architecture: {e}", path.display()))?;
        let mut values = Vec::new();
        for (name, shape, _) in mlp.named_parameters() {
            let t = st
                .tensor(&name)
                .with_context(|| format!("{}: missing tensor `{name}`", path.display()))?;
            if t.dtype() != Dtype::F32 || t.shape() != shape.as_slice() {
                bail!(
                    "{}: tensor `{name}` is {:?} {:?}, expected F32 {shape:?}",
                    path.display(),
                    t.dtype(),
                    t.shape()
                );
            }
            values.push(
                t.data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            );
        }
        mlp.set_parameters(values);
        Ok(mlp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_every_parameter() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        let a = Network::new(&[4, 6, 2], 0.25, 3);
        a.save(&path).unwrap();
        let b = Network::load(&path, 0).unwrap();
        assert_eq!(a.named_parameters(), b.named_parameters());
        assert_eq!(b.dropout(), 0.25);
        assert!(Network::load(&dir.path().join("missing"), 0).is_err());
    }

    #[test]
    fn round_trip_keeps_a_convolutional_torso() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.safetensors");
        let arch = Architecture {
            input_shape: vec![2, 9, 9],
            conv: vec![crate::nn::ConvSpec {
                out_channels: 3,
                kernel: 3,
                stride: 2,
            }],
            hidden: vec![5],
            outputs: 4,
            dropout: 0.0,
        };
        let a = Network::build(&arch, 1).unwrap();
        a.save(&path).unwrap();
        let b = Network::load(&path, 0).unwrap();
        assert_eq!(b.architecture(), &arch);
        assert_eq!(a.named_parameters(), b.named_parameters());
        let x: Vec<f32> = (0..162).map(|i| (i as f32 * 0.37).sin()).collect();
        assert_eq!(a.logits(&x, 1, false), b.logits(&x, 1, false));
    }
}
