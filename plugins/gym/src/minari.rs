//! Minari datasets (<https://minari.farama.org>), read and written through Minari's own Python
//! package (`minari_bridge.py`, run in the bridge's interpreter), so both of its storage
//! backends (HDF5 and Arrow) work exactly as Minari reads and writes them.
//!
//! - [`MinariDataset`]: the dataset plugin `minari` (`[demonstrations] minari = "<id or
//!   folder>"`): a local dataset's observations, actions, next observations (the episode's
//!   next observation), terminations and truncations become the clean demonstrations; rewards
//!   are kept for the demonstrator's return in the metadata only. Discrete action spaces and
//!   numeric Box observations only; anything else is refused naming the dataset and what it
//!   has.
//! - [`export`]: writes demonstrations with their clean labels as `actions` and noisy labels
//!   as `infos["noisy_actions"]` (what `usn demos export` does).

use crate::python::{self, missing_package_in, missing_package_message, PythonInfo};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde::Deserialize;
use std::ffi::CString;
use std::path::{Path, PathBuf};
use usn_core::dataset::{DatasetContext, DatasetInfo, DatasetPlugin};
use usn_core::demos::{DemoMeta, Demonstrations};
use usn_core::eval::mean_std;
use usn_core::learner::LabelKind;
use usn_core::obs::{NextStates, Observations};
use usn_core::params::{params_from_table, ParamError};

/// The Python side, compiled into a module of its own on each use.
const BRIDGE: &str = include_str!("minari_bridge.py");

/// The plugin `minari`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MinariDataset;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// A local dataset id (`cartpole/expert-v0`, under `MINARI_DATASETS_PATH`, else
    /// `~/.minari/datasets`) or a dataset folder (relative to the recipe's).
    id: String,
}

/// What `describe` in `minari_bridge.py` returns.
#[derive(Debug, Clone)]
struct Described {
    data: String,
    id: String,
    shape: Vec<usize>,
    num_actions: usize,
    steps: usize,
    episodes: usize,
    env_id: Option<String>,
    format: String,
    files: Vec<String>,
}

/// Run `f` with the bridge module imported (Minari, numpy and gymnasium imported by it); an
/// error is a message for the user: what Minari said about the dataset (a `ValueError` of
/// the bridge), a missing package and its fix, or Python's own error.
fn with_bridge<R>(
    f: impl for<'py> FnOnce(Python<'py>, &Bound<'py, PyModule>) -> PyResult<R>,
) -> Result<R, String> {
    let info = python::python()?;
    python::attach(|py| {
        for package in ["numpy", "gymnasium", "minari"] {
            python::import(py, info, package)?;
        }
        let code = CString::new(BRIDGE).expect("no NUL in the bridge's source");
        let module = PyModule::from_code(py, &code, c"minari_bridge.py", c"usn_minari_bridge")
            .map_err(|e| format!("loading usn's Minari bridge: {e}"))?;
        f(py, &module).map_err(|e| failure(py, info, &e))
    })
}

fn failure(py: Python<'_>, info: &PythonInfo, e: &PyErr) -> String {
    if let Some((package, detail)) = missing_package_in(py, e) {
        let package = match package.as_str() {
            "PIL" => "pillow (Minari's HDF5 backend needs it)".to_string(),
            "h5py" => "h5py (minari[hdf5])".to_string(),
            "pyarrow" => "pyarrow (minari[arrow])".to_string(),
            "jax" => "jax (minari[create])".to_string(),
            other => other.to_string(),
        };
        return missing_package_message(&package, info, &detail);
    }
    if e.is_instance_of::<pyo3::exceptions::PyValueError>(py) {
        let msg = e
            .value(py)
            .str()
            .map(|s| s.to_string())
            .unwrap_or_else(|_| e.to_string());
        return msg;
    }
    // Anything else (Python, Minari itself) as Python says it.
    format!("Minari: {e} (the Python in use: {})", info.description)
}

fn describe(id: &str, base: &Path) -> Result<Described, String> {
    with_bridge(|_py, m| {
        let d = m
            .getattr("describe")?
            .call1((id, base.to_string_lossy().as_ref()))?;
        let d = d.cast::<PyDict>()?;
        let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
            d.get_item(k)?
                .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(k.to_string()))
        };
        Ok(Described {
            data: get("data")?.extract()?,
            id: get("id")?.extract()?,
            shape: get("shape")?.extract()?,
            num_actions: get("num_actions")?.extract()?,
            steps: get("steps")?.extract()?,
            episodes: get("episodes")?.extract()?,
            env_id: get("env_id")?.extract()?,
            format: get("format")?.extract()?,
            files: get("files")?.extract()?,
        })
    })
}

/// Little-endian `f32` values.
fn f32s(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect()
}

fn open(params: &toml::Table, ctx: &DatasetContext<'_>) -> Result<(Params, Described), ParamError> {
    let p: Params = params_from_table(params)?;
    // Both a dataset Minari cannot serve and a missing package are about this key.
    let d = describe(&p.id, ctx.base_dir).map_err(|e| ParamError::param("id", e))?;
    Ok((p, d))
}

impl DatasetPlugin for MinariDataset {
    fn name(&self) -> &str {
        "minari"
    }

    fn summary(&self) -> &str {
        "a local Minari dataset (id or folder; HDF5 or Arrow, through Minari's Python package): \
         Discrete actions, Box observations; params: id"
    }

    fn describe(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<DatasetInfo, ParamError> {
        let (p, d) = open(params, ctx)?;
        Ok(DatasetInfo {
            state_shape: d.shape.clone(),
            num_classes: d.num_actions,
            labels: LabelKind::Action,
            side_columns: Vec::new(),
            transitions: true,
            env_id: d.env_id.clone(),
            files: d.files.iter().map(PathBuf::from).collect(),
            source: format!(
                "the Minari dataset `{}` at {} ({} storage, {} episodes, {} steps)",
                if d.id.is_empty() { &p.id } else { &d.id },
                d.data,
                d.format,
                d.episodes,
                d.steps
            ),
        })
    }

    fn load(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> anyhow::Result<Demonstrations> {
        let (p, d) = open(params, ctx).map_err(|e| anyhow::anyhow!("{e}"))?;
        struct Loaded {
            states: Vec<f32>,
            next_states: Vec<f32>,
            actions: Vec<i64>,
            terminated: Vec<u8>,
            truncated: Vec<u8>,
            rewards: Vec<f32>,
            steps: usize,
            returns: Vec<f64>,
        }
        let l = with_bridge(|_py, m| {
            let r = m
                .getattr("load")?
                .call1((p.id.as_str(), ctx.base_dir.to_string_lossy().as_ref()))?;
            let r = r.cast::<PyDict>()?;
            let bytes = |k: &str| -> PyResult<Vec<u8>> {
                let v = r
                    .get_item(k)?
                    .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(k.to_string()))?;
                Ok(v.cast::<PyBytes>()?.as_bytes().to_vec())
            };
            let get = |k: &str| -> PyResult<Bound<'_, PyAny>> {
                r.get_item(k)?
                    .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(k.to_string()))
            };
            Ok(Loaded {
                states: f32s(&bytes("states")?),
                next_states: f32s(&bytes("next_states")?),
                actions: bytes("actions")?
                    .chunks_exact(8)
                    .map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect(),
                terminated: bytes("terminated")?,
                truncated: bytes("truncated")?,
                rewards: f32s(&bytes("rewards")?),
                steps: get("steps")?.extract()?,
                returns: get("episode_returns")?.extract()?,
            })
        })
        .map_err(anyhow::Error::msg)?;
        let name = if d.id.is_empty() { &p.id } else { &d.id };
        let actions = l
            .actions
            .iter()
            .map(|&a| {
                u32::try_from(a)
                    .ok()
                    .filter(|&a| (a as usize) < d.num_actions)
                    .ok_or_else(|| {
                        anyhow::anyhow!(
                            "Minari dataset `{name}`: action {a} is outside its action space \
                             Discrete({})",
                            d.num_actions
                        )
                    })
            })
            .collect::<anyhow::Result<Vec<u32>>>()?;
        let (mean, std) = if l.returns.is_empty() {
            (None, None)
        } else {
            let (m, s) = mean_std(&l.returns);
            (Some(m), Some(s))
        };
        let dim = d.shape.iter().product();
        let rows = |values: Vec<f32>| {
            anyhow::ensure!(
                values.len() == l.steps * dim,
                "Minari dataset `{name}`: {} observation values for {} steps of {dim}",
                values.len(),
                l.steps
            );
            // Frames of `k / 255` values are held as bytes.
            Ok(Observations::from_f32(values, dim))
        };
        let states = rows(l.states)?;
        // Stored only where not the next transition's state, bit for bit.
        let next_states = NextStates::from_rows(states.view(), rows(l.next_states)?.view());
        Ok(Demonstrations {
            meta: DemoMeta {
                env_id: d.env_id.clone().unwrap_or_default(),
                expert_id: format!("minari:{name}"),
                episodes: l.returns.len(),
                steps: l.steps,
                expert_return_mean: mean,
                expert_return_std: std,
                episode_returns: l.returns,
                seed: ctx.seed,
                state_dim: dim,
                state_shape: d.shape.clone(),
                num_actions: d.num_actions,
                labels: LabelKind::Action,
                side_columns: Vec::new(),
                source: None,
                checksum: None,
            },
            states,
            actions,
            next_states,
            terminated: l.terminated.iter().map(|&b| b != 0).collect(),
            truncated: l.truncated.iter().map(|&b| b != 0).collect(),
            rewards: l.rewards,
            side: Vec::new(),
        })
    }
}

/// Where and how [`export`] writes a dataset.
#[derive(Debug, Clone)]
pub struct ExportSpec {
    /// The datasets folder (what `MINARI_DATASETS_PATH` names); the dataset goes to
    /// `<root>/<dataset_id>/`.
    pub root: PathBuf,
    /// The Minari dataset id (`namespace/name-v0`); it must not exist yet.
    pub dataset_id: String,
    /// A gymnasium id the data was recorded in (its spec is stored), if any.
    pub env_id: Option<String>,
    /// Minari's `description` (usn writes the noise setting there, as JSON).
    pub description: String,
    /// Minari's `data_format` (`hdf5`, `arrow`), `None` for Minari's default.
    pub data_format: Option<String>,
}

/// Write `demos` as a Minari dataset through `minari.create_dataset_from_buffers`: one episode
/// per run of transitions ending in a terminated or truncated one, `actions` the clean labels,
/// `infos["noisy_actions"]` the `noisy` ones (one entry per observation: entry t labels
/// `actions[t]`; the episode's last observation has none, -1). Observations are stored
/// losslessly (no JPEG encoding). Returns the dataset's folder.
pub fn export(spec: &ExportSpec, demos: &Demonstrations, noisy: &[u32]) -> anyhow::Result<PathBuf> {
    anyhow::ensure!(
        noisy.len() == demos.len(),
        "{} noisy labels for {} transitions",
        noisy.len(),
        demos.len()
    );
    anyhow::ensure!(
        demos.meta.labels == LabelKind::Action && demos.meta.side_columns.is_empty(),
        "a Minari dataset holds actions: these demonstrations have {} labels{}",
        demos.meta.labels.name(),
        if demos.meta.side_columns.is_empty() {
            String::new()
        } else {
            format!(" and side columns {:?}", demos.meta.side_columns)
        }
    );
    let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    // Observations go to the bridge as f32 (frames held as bytes are decoded row by row).
    let le_rows = |len: usize, dim: usize, row_into: &dyn Fn(usize, &mut [f32])| {
        let mut out = Vec::with_capacity(len * dim * 4);
        let mut row = vec![0.0f32; dim];
        for i in 0..len {
            row_into(i, &mut row);
            out.extend(row.iter().flat_map(|x| x.to_le_bytes()));
        }
        out
    };
    let (n, dim) = (demos.len(), demos.meta.state_dim);
    let states = le_rows(n, dim, &|i, row| demos.states.row_into(i, row));
    let next = demos.next_view();
    let next_states = le_rows(n, dim, &|i, row| next.row_into(i, row));
    let le32 = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let flags = |v: &[bool]| v.iter().map(|&b| b as u8).collect::<Vec<u8>>();
    let path: String = with_bridge(|py, m| {
        let kw = PyDict::new(py);
        kw.set_item("root", spec.root.to_string_lossy().as_ref())?;
        kw.set_item("dataset_id", spec.dataset_id.as_str())?;
        kw.set_item("shape", demos.meta.shape())?;
        kw.set_item("num_actions", demos.meta.num_actions)?;
        kw.set_item("states", PyBytes::new(py, &states))?;
        kw.set_item("next_states", PyBytes::new(py, &next_states))?;
        kw.set_item("actions", PyBytes::new(py, &le32(&demos.actions)))?;
        kw.set_item("noisy", PyBytes::new(py, &le32(noisy)))?;
        kw.set_item("terminated", PyBytes::new(py, &flags(&demos.terminated)))?;
        kw.set_item("truncated", PyBytes::new(py, &flags(&demos.truncated)))?;
        kw.set_item("rewards", PyBytes::new(py, &le(&demos.rewards)))?;
        kw.set_item("env_id", spec.env_id.as_deref())?;
        kw.set_item("description", spec.description.as_str())?;
        kw.set_item("data_format", spec.data_format.as_deref())?;
        m.getattr("export")?.call((), Some(&kw))?.extract()
    })
    .map_err(|e| anyhow::anyhow!("writing Minari dataset `{}`: {e}", spec.dataset_id))?;
    Ok(PathBuf::from(path))
}
