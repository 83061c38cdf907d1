//! `dataset = "carla"` (cargo feature `carla`): the CARLA imitation-learning dataset of
//! Codevilla et al. 2018 (`carla-simulator/imitation-learning`, the paper's Appendix A), read
//! from its HDF5 files. Each file holds
//! - `rgb`: `n × 88 × 200 × 3` unsigned bytes (the centre camera; any `n × h × w × 3` is
//!   accepted),
//! - `targets`: `n × 28` float32, of which (the README's 1-based list, here 0-based) steer is
//!   column [`STEER`], gas [`GAS`], brake [`BRAKE`], speed [`SPEED`] and the high-level
//!   command [`COMMAND`] (2 follow lane, 3 left, 4 right, 5 straight).
//!
//! What a recipe gets: states the images as `3 × h × w` floats `byte / 255` (each pixel's
//! value exactly, channel-major), divided into `downsample × downsample` blocks averaged when
//! asked; labels the commands minus 2 (this crate's [`crate::world::FOLLOW`] … numbering);
//! side columns `speed`, `steer`, `accel = gas − brake` (the paper's acceleration), `gas` and
//! `brake`. Each file is one stretch of driving: the next state of a frame is the file's next
//! frame, and its last frame ends the stretch (`truncated`; its next state is itself). Files
//! are read in the order of their names.

use crate::NUM_COMMANDS;
use hdf5::types::{FloatSize, IntSize, TypeDescriptor};
use hdf5_metno as hdf5;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use usn_core::dataset::{DatasetContext, DatasetInfo, DatasetPlugin};
use usn_core::demos::{DemoMeta, Demonstrations};
use usn_core::learner::LabelKind;
use usn_core::obs::{NextStates, Observations};
use usn_core::params::{params_from_table, ParamError};

/// Column of `targets` holding the steer.
pub const STEER: usize = 0;
/// Column of `targets` holding the gas.
pub const GAS: usize = 1;
/// Column of `targets` holding the brake.
pub const BRAKE: usize = 2;
/// Column of `targets` holding the speed.
pub const SPEED: usize = 10;
/// Column of `targets` holding the high-level command (2 follow, 3 left, 4 right, 5 straight).
pub const COMMAND: usize = 24;

/// The side columns of a CARLA set.
pub const CARLA_SIDE_COLUMNS: [&str; 5] = ["speed", "steer", "accel", "gas", "brake"];

/// The `[demonstrations.params]` of `dataset = "carla"`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CarlaParams {
    /// A folder of `.h5` files (e.g. the dataset's `SeqTrain`), or one `.h5` file.
    pub path: String,
    /// Read at most this many files (in name order; default: all).
    #[serde(default)]
    pub max_files: Option<usize>,
    /// Average `downsample × downsample` pixel blocks (default 1: the images as they are).
    #[serde(default = "one")]
    pub downsample: usize,
}

fn one() -> usize {
    1
}

/// The registered plugin (`dataset = "carla"`).
#[derive(Debug, Clone, Copy, Default)]
pub struct CarlaDataset;

/// One file's layout.
struct Layout {
    frames: usize,
    height: usize,
    width: usize,
}

fn layout_error(file: &Path, message: String) -> ParamError {
    ParamError::param("path", format!("`{}`: {message}", file.display()))
}

const EXPECTED: &str = "`rgb`: n × 88 × 200 × 3 unsigned bytes and `targets`: n × 28 float32";

/// Check one file's datasets (without reading them).
fn inspect(file: &Path) -> Result<Layout, ParamError> {
    let f = hdf5::File::open(file)
        .map_err(|e| layout_error(file, format!("cannot open it as HDF5: {e}")))?;
    let dataset = |name: &str| {
        f.dataset(name).map_err(|_| {
            layout_error(
                file,
                format!("has no dataset `{name}` (expected {EXPECTED})"),
            )
        })
    };
    let (rgb, targets) = (dataset("rgb")?, dataset("targets")?);
    let descriptor = |d: &hdf5::Dataset, name: &str| {
        d.dtype()
            .and_then(|t| t.to_descriptor())
            .map_err(|e| layout_error(file, format!("dataset `{name}`: unreadable type: {e}")))
    };
    let rs = rgb.shape();
    if descriptor(&rgb, "rgb")? != TypeDescriptor::Unsigned(IntSize::U1)
        || rs.len() != 4
        || rs[3] != 3
        || rs[1] == 0
        || rs[2] == 0
    {
        return Err(layout_error(
            file,
            format!(
                "dataset `rgb` is {:?} of shape {rs:?}; expected unsigned bytes of shape \
                 n × height × width × 3 (88 × 200 in the CARLA dataset)",
                descriptor(&rgb, "rgb")?
            ),
        ));
    }
    let ts = targets.shape();
    if descriptor(&targets, "targets")? != TypeDescriptor::Float(FloatSize::U4)
        || ts.len() != 2
        || ts[1] <= COMMAND
    {
        return Err(layout_error(
            file,
            format!(
                "dataset `targets` is {:?} of shape {ts:?}; expected float32 of shape n × 28 \
                 (at least {} columns: the command is column {COMMAND})",
                descriptor(&targets, "targets")?,
                COMMAND + 1
            ),
        ));
    }
    if ts[0] != rs[0] || rs[0] == 0 {
        return Err(layout_error(
            file,
            format!(
                "datasets `rgb` and `targets` hold {} and {} frames; expected the same number, \
                 at least 1",
                rs[0], ts[0]
            ),
        ));
    }
    Ok(Layout {
        frames: rs[0],
        height: rs[1],
        width: rs[2],
    })
}

impl CarlaDataset {
    /// The files `params` names, each checked, and the common image size.
    fn open(
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<(CarlaParams, Vec<(PathBuf, Layout)>), ParamError> {
        let p: CarlaParams = params_from_table(params)?;
        if !(1..=16).contains(&p.downsample) {
            return Err(ParamError::param(
                "downsample",
                format!("`downsample` must be in 1..=16, got {}", p.downsample),
            ));
        }
        if p.max_files == Some(0) {
            return Err(ParamError::param(
                "max_files",
                "`max_files` must be at least 1",
            ));
        }
        let root = ctx.resolve(&p.path);
        let mut files: Vec<PathBuf> = if root.is_dir() {
            std::fs::read_dir(&root)
                .map_err(|e| {
                    ParamError::param("path", format!("cannot list `{}`: {e}", root.display()))
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "h5" || x == "hdf5"))
                .collect()
        } else if root.is_file() {
            vec![root.clone()]
        } else {
            return Err(ParamError::param(
                "path",
                format!(
                    "`{}` is neither a folder of .h5 files nor a file",
                    root.display()
                ),
            ));
        };
        files.sort();
        if files.is_empty() {
            return Err(ParamError::param(
                "path",
                format!("`{}` holds no .h5 files", root.display()),
            ));
        }
        files.truncate(p.max_files.unwrap_or(usize::MAX));
        let mut out: Vec<(PathBuf, Layout)> = Vec::with_capacity(files.len());
        for f in files {
            let layout = inspect(&f)?;
            if let Some((first, l)) = out.first() {
                if (l.height, l.width) != (layout.height, layout.width) {
                    return Err(layout_error(
                        &f,
                        format!(
                            "its images are {} × {}, those of `{}` {} × {}",
                            layout.height,
                            layout.width,
                            first.display(),
                            l.height,
                            l.width
                        ),
                    ));
                }
            }
            if layout.height % p.downsample != 0 || layout.width % p.downsample != 0 {
                return Err(ParamError::param(
                    "downsample",
                    format!(
                        "`downsample` = {} does not divide the images' {} × {}",
                        p.downsample, layout.height, layout.width
                    ),
                ));
            }
            out.push((f, layout));
        }
        Ok((p, out))
    }
}

impl DatasetPlugin for CarlaDataset {
    fn name(&self) -> &str {
        "carla"
    }

    fn summary(&self) -> &str {
        "the CARLA imitation-learning dataset's HDF5 files (rgb, targets; Codevilla et al. 2018); params: path, max_files, downsample"
    }

    fn describe(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> Result<DatasetInfo, ParamError> {
        let (p, files) = Self::open(params, ctx)?;
        let (h, w) = (
            files[0].1.height / p.downsample,
            files[0].1.width / p.downsample,
        );
        let frames: usize = files.iter().map(|(_, l)| l.frames).sum();
        Ok(DatasetInfo {
            state_shape: vec![3, h, w],
            num_classes: NUM_COMMANDS,
            labels: LabelKind::Command,
            side_columns: CARLA_SIDE_COLUMNS.iter().map(|s| s.to_string()).collect(),
            transitions: true,
            env_id: None,
            source: format!(
                "the CARLA imitation-learning dataset: {} files, {frames} frames of {h} × {w}, from {}",
                files.len(),
                ctx.resolve(&p.path).display()
            ),
            files: files.into_iter().map(|(f, _)| f).collect(),
        })
    }

    fn load(
        &self,
        params: &toml::Table,
        ctx: &DatasetContext<'_>,
    ) -> anyhow::Result<Demonstrations> {
        let (p, files) =
            Self::open(params, ctx).map_err(|e| anyhow::anyhow!("{}: {}", e.key, e.message))?;
        let k = p.downsample;
        let (h, w) = (files[0].1.height, files[0].1.width);
        let (oh, ow) = (h / k, w / k);
        let dim = 3 * oh * ow;
        let frames: usize = files.iter().map(|(_, l)| l.frames).sum();
        let mut demos = Demonstrations {
            meta: DemoMeta {
                env_id: "carla".to_string(),
                expert_id: "carla-autopilot".to_string(),
                episodes: files.len(),
                steps: frames,
                expert_return_mean: None,
                expert_return_std: None,
                episode_returns: Vec::new(),
                seed: ctx.seed,
                state_dim: dim,
                state_shape: vec![3, oh, ow],
                num_actions: NUM_COMMANDS,
                labels: LabelKind::Command,
                side_columns: CARLA_SIDE_COLUMNS.iter().map(|s| s.to_string()).collect(),
                source: None,
                checksum: None,
            },
            states: Observations::with_capacity(dim, frames),
            actions: Vec::with_capacity(frames),
            next_states: NextStates::new(dim),
            terminated: Vec::with_capacity(frames),
            truncated: Vec::with_capacity(frames),
            rewards: Vec::with_capacity(frames),
            side: Vec::with_capacity(frames * CARLA_SIDE_COLUMNS.len()),
        };
        let scale = 1.0 / (255.0 * (k * k) as f32);
        for (file, layout) in &files {
            let read = |name: &str| -> anyhow::Result<hdf5::Dataset> {
                hdf5::File::open(file)
                    .and_then(|f| f.dataset(name))
                    .map_err(|e| anyhow::anyhow!("`{}`: dataset `{name}`: {e}", file.display()))
            };
            let rgb: Vec<u8> = read("rgb")?
                .read_raw()
                .map_err(|e| anyhow::anyhow!("`{}`: reading dataset `rgb`: {e}", file.display()))?;
            let targets_ds = read("targets")?;
            let cols = targets_ds.shape()[1];
            let targets: Vec<f32> = targets_ds.read_raw().map_err(|e| {
                anyhow::anyhow!("`{}`: reading dataset `targets`: {e}", file.display())
            })?;
            let n = layout.frames;
            let first = demos.states.len();
            let mut row = Vec::with_capacity(dim);
            for i in 0..n {
                let t = &targets[i * cols..(i + 1) * cols];
                let c = t[COMMAND];
                anyhow::ensure!(
                    [2.0, 3.0, 4.0, 5.0].contains(&c),
                    "`{}`: frame {i} of dataset `targets` has the command {c} in column \
                     {COMMAND}; expected 2 (follow), 3 (left), 4 (right) or 5 (straight)",
                    file.display()
                );
                demos.actions.push(c as u32 - 2);
                demos.side.extend_from_slice(&[
                    t[SPEED],
                    t[STEER],
                    t[GAS] - t[BRAKE],
                    t[GAS],
                    t[BRAKE],
                ]);
                let image = &rgb[i * h * w * 3..(i + 1) * h * w * 3];
                row.clear();
                for ch in 0..3 {
                    for r in 0..oh {
                        for col in 0..ow {
                            let at = |dr: usize, dc: usize| {
                                u32::from(image[((r * k + dr) * w + col * k + dc) * 3 + ch])
                            };
                            row.push(if k == 1 {
                                // Exactly the byte's value over 255.
                                at(0, 0) as f32 / 255.0
                            } else {
                                let sum: u32 = (0..k)
                                    .flat_map(|dr| (0..k).map(move |dc| (dr, dc)))
                                    .map(|(dr, dc)| at(dr, dc))
                                    .sum();
                                sum as f32 * scale
                            });
                        }
                    }
                }
                // Bytes over 255 (no downsampling) are held as bytes, averages as f32.
                demos.states.push(&row);
                demos.rewards.push(0.0);
                demos.terminated.push(false);
                demos.truncated.push(i + 1 == n);
            }
            // Next states: the file's next frame; its last frame's is itself.
            // (Read from the states, never stored twice.)
            if n > 0 {
                for _ in first + 1..demos.states.len() {
                    demos.next_states.push_following();
                }
                let last = demos.states.row(demos.states.len() - 1).into_owned();
                demos.next_states.push_own(&last);
            }
        }
        Ok(demos)
    }
}
