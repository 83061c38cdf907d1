//! `dataset = "npy"`: a folder written by [`Demonstrations::save`] (`states.npy`,
//! `actions.npy`, …, `meta.json` with its checksum), such as a demonstration cache entry or a
//! set a program of yours wrote with usn-core.

use super::{DatasetContext, DatasetInfo, DatasetPlugin};
use crate::demos::{array_files, DemoMeta, Demonstrations};
use crate::params::{params_from_table, ParamError};
use serde::Deserialize;
use std::path::PathBuf;

/// The built-in dataset plugin for saved usn demonstration folders.
#[derive(Debug, Clone, Copy, Default)]
pub struct NpyDataset;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// The folder, relative to the recipe's.
    path: String,
}

impl NpyDataset {
    /// The folder `params.path` names, and its metadata.
    fn open(
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<(PathBuf, DemoMeta), ParamError> {
        let p: Params = params_from_table(params)?;
        let dir = ctx.resolve(&p.path);
        let bad = |m: String| ParamError::param("path", m);
        if !dir.is_dir() {
            return Err(bad(format!(
                "`{}` is not a folder (a demonstration folder written by usn: states.npy, \
                 actions.npy, …, meta.json)",
                dir.display()
            )));
        }
        if Demonstrations::is_old_layout(&dir) {
            return Err(bad(format!(
                "`{}` holds the old layout (one dones.npy), which usn no longer reads",
                dir.display()
            )));
        }
        let meta_path = dir.join("meta.json");
        let meta = DemoMeta::read(&meta_path).map_err(|e| bad(format!("{e:#}")))?;
        for f in array_files(&meta) {
            if !dir.join(f).is_file() {
                return Err(bad(format!(
                    "`{}` has no `{f}` (its meta.json says it should)",
                    dir.display()
                )));
            }
        }
        Ok((dir, meta))
    }
}

impl DatasetPlugin for NpyDataset {
    fn name(&self) -> &str {
        "npy"
    }

    fn summary(&self) -> &str {
        "a saved usn demonstration folder (.npy files + meta.json, checksum verified); params: path"
    }

    fn describe(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<DatasetInfo, ParamError> {
        let (dir, meta) = Self::open(params, ctx)?;
        let mut files = vec![dir.join("meta.json")];
        files.extend(array_files(&meta).into_iter().map(|f| dir.join(f)));
        Ok(DatasetInfo {
            state_shape: meta.shape(),
            num_classes: meta.num_actions,
            labels: meta.labels,
            side_columns: meta.side_columns.clone(),
            transitions: true,
            env_id: (!meta.env_id.is_empty()).then(|| meta.env_id.clone()),
            files,
            // The ids are the file's text: shown escaped, never obeyed by a terminal.
            source: format!(
                "the usn demonstration folder {} ({} steps of `{}` from expert `{}`)",
                crate::text::printable(&dir.display().to_string()),
                meta.steps,
                crate::text::markdown_inline(&meta.env_id),
                crate::text::markdown_inline(&meta.expert_id)
            ),
        })
    }

    fn load(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> anyhow::Result<Demonstrations> {
        let (dir, _) = Self::open(params, ctx).map_err(|e| anyhow::anyhow!("{e}"))?;
        Demonstrations::load(&dir)
    }
}
