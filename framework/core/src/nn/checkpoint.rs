//! Saving and loading a [`super::Network`] or a [`super::MultiHead`] as safetensors (readable
//! from Python with `safetensors.numpy.load_file`). The architecture is stored in the metadata
//! as JSON (`architecture` for a network, `multihead_architecture` for a multi-head network);
//! network files that have only `sizes` and `dropout` (dense networks saved before torsos
//! existed) still load.

use super::{Architecture, MultiHead, MultiHeadArchitecture, Network};
use anyhow::{bail, Context};
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::Path;

/// The metadata key of a multi-head network's architecture.
const MULTIHEAD_KEY: &str = "multihead_architecture";

/// Write `params` (`(name, shape, values)`) to `path` with the metadata `(key, json)`.
fn write(
    params: &[(String, Vec<usize>, Vec<f32>)],
    (key, json): (&str, String),
    path: &Path,
) -> anyhow::Result<()> {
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
    let meta = HashMap::from([(key.to_string(), json)]);
    safetensors::serialize_to_file(views, &Some(meta), path)
        .with_context(|| format!("writing {}", path.display()))
}

/// The largest network file read (2 GiB; the Nature-DQN network is 7 MB).
pub const MAX_CHECKPOINT_BYTES: u64 = 2 << 30;

/// The file's bytes and metadata (a regular file of at most [`MAX_CHECKPOINT_BYTES`]).
fn read(path: &Path) -> anyhow::Result<(Vec<u8>, HashMap<String, String>)> {
    let bytes =
        crate::files::read_bounded(path, MAX_CHECKPOINT_BYTES, "a saved network (safetensors)")?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .with_context(|| format!("{}: not a safetensors file", path.display()))?;
    let meta = header.metadata().clone().unwrap_or_default();
    Ok((bytes, meta))
}

/// The values of the tensors named and shaped as in `expected` (`(name, shape, _)`).
fn tensors(
    bytes: &[u8],
    expected: &[(String, Vec<usize>, Vec<f32>)],
    path: &Path,
) -> anyhow::Result<Vec<Vec<f32>>> {
    let st = safetensors::SafeTensors::deserialize(bytes)?;
    let mut values = Vec::new();
    for (name, shape, _) in expected {
        let t = st
            .tensor(name)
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
    Ok(values)
}

impl Network {
    /// Write the parameters to `path` (safetensors; the [`Architecture`] in the metadata).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let json = serde_json::to_string(self.architecture())?;
        write(&self.named_parameters(), ("architecture", json), path)
    }

    /// Read a network written by [`Network::save`]; `seed` seeds its dropout generator.
    pub fn load(path: &Path, seed: u64) -> anyhow::Result<Self> {
        let (bytes, meta) = read(path)?;
        let arch: Architecture = match meta.get("architecture") {
            Some(json) => serde_json::from_str(json)
                .with_context(|| format!("{}: bad `architecture` metadata", path.display()))?,
            None if meta.contains_key(MULTIHEAD_KEY) => bail!(
                "{}: a multi-head network (load it with MultiHead::load)",
                path.display()
            ),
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
        let values = tensors(&bytes, &mlp.named_parameters(), path)?;
        mlp.set_parameters(values);
        Ok(mlp)
    }
}

impl MultiHead {
    /// Write the parameters to `path` (safetensors; the [`MultiHeadArchitecture`] in the
    /// metadata as `multihead_architecture`).
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let json = serde_json::to_string(self.architecture())?;
        write(&self.named_parameters(), (MULTIHEAD_KEY, json), path)
    }

    /// Read a network written by [`MultiHead::save`]; `seed` seeds its dropout generator.
    pub fn load(path: &Path, seed: u64) -> anyhow::Result<Self> {
        let (bytes, meta) = read(path)?;
        let json = meta.get(MULTIHEAD_KEY).with_context(|| {
            format!(
                "{}: no `{MULTIHEAD_KEY}` metadata (not a multi-head network)",
                path.display()
            )
        })?;
        let arch: MultiHeadArchitecture = serde_json::from_str(json)
            .with_context(|| format!("{}: bad `{MULTIHEAD_KEY}` metadata", path.display()))?;
        let mut net = MultiHead::build(&arch, seed)
            .map_err(|e| anyhow::anyhow!("{}: impossible architecture: {e}", path.display()))?;
        let values = tensors(&bytes, &net.named_parameters(), path)?;
        net.set_parameters(values);
        Ok(net)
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

    #[test]
    fn round_trip_keeps_a_multi_head_network() {
        use crate::nn::{HeadSpec, MultiHead, MultiHeadArchitecture};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.safetensors");
        let arch = MultiHeadArchitecture {
            input_shape: vec![2, 9, 9],
            conv: vec![crate::nn::ConvSpec {
                out_channels: 3,
                kernel: 3,
                stride: 2,
            }],
            trunk: vec![5],
            heads: vec![
                HeadSpec::new("q", vec![], 3),
                HeadSpec::new("g", vec![4], 3),
            ],
            dropout: 0.0,
        };
        let a = MultiHead::build(&arch, 2).unwrap();
        a.save(&path).unwrap();
        let b = MultiHead::load(&path, 0).unwrap();
        assert_eq!(b.architecture(), &arch);
        assert_eq!(a.named_parameters(), b.named_parameters());
        let x: Vec<f32> = (0..162).map(|i| (i as f32 * 0.37).sin()).collect();
        assert_eq!(a.outputs(&x, 1, false), b.outputs(&x, 1, false));
        let err = Network::load(&path, 0).unwrap_err().to_string();
        assert!(err.contains("MultiHead::load"), "{err}");
        let net = dir.path().join("n.safetensors");
        Network::new(&[3, 2], 0.0, 1).save(&net).unwrap();
        assert!(MultiHead::load(&net, 0).is_err());
    }
}
