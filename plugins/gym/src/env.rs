//! [`GymEnv`]: a gymnasium environment with a Discrete action space behind the [`Env`] trait.

use crate::python::{self, missing_package_in, missing_package_message, PythonInfo};
use pyo3::buffer::PyBuffer;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use usn_core::env::{Env, StepOutcome};

/// The prefix of the environment ids the bridge serves: `gym:<gymnasium id>`.
pub const PREFIX: &str = "gym:";

/// The recipe parameter that turns on the Atari preprocessing (not passed to `gymnasium.make`).
pub const ATARI: &str = "atari";

/// Frames stacked into one observation by `atari = true`.
pub const ATARI_FRAME_STACK: usize = 4;

/// A gymnasium environment (`gymnasium.make(id, **params)`) with a Discrete action space.
///
/// Each step is one call of the bound `env.step`; the observation is copied out of the
/// returned numpy array through the buffer protocol into a flat `f32` vector (row-major in
/// the observation space's shape, [`Env::observation_shape`]).
///
/// With the parameter `atari = true` (ALE ids only) the environment is made with
/// `frameskip = 1` and wrapped the way the Nature DQN saw Atari: gymnasium's
/// `AtariPreprocessing` (up to 30 no-op actions at reset, frame-skip 4 with max-pooling of
/// the last two frames, grayscale, 84 × 84, pixels scaled to `[0, 1]`) and
/// `FrameStackObservation` of the last 4 frames, so observations are `4 × 84 × 84`.
pub struct GymEnv {
    id: String,
    shape: Vec<usize>,
    env: Py<PyAny>,
    step: Py<PyAny>,
    reset: Py<PyAny>,
    as_f32: Py<PyAny>,
    action_start: i64,
    num_actions: usize,
    obs: Vec<f32>,
}

/// Convert recipe parameters (scalars) into `gymnasium.make` keyword arguments.
fn kwargs<'py>(py: Python<'py>, params: &toml::Table) -> anyhow::Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in params {
        match v {
            toml::Value::String(s) => d.set_item(k, s)?,
            toml::Value::Integer(i) => d.set_item(k, i)?,
            toml::Value::Float(f) => d.set_item(k, f)?,
            toml::Value::Boolean(b) => d.set_item(k, b)?,
            other => anyhow::bail!(
                "parameter `{k}`: only strings, numbers and booleans are passed to \
                 gymnasium.make, got {}",
                other.type_str()
            ),
        }
    }
    Ok(d)
}

impl GymEnv {
    /// `gymnasium.make` the environment `id` (`gym:<gymnasium id>` or the bare gymnasium id).
    /// Fails with one clear message if Python or a package is missing, or if the action space
    /// is not Discrete.
    pub fn make(id: &str, params: &toml::Table) -> anyhow::Result<Self> {
        let gym_id = id.strip_prefix(PREFIX).unwrap_or(id);
        let info = python::python().map_err(anyhow::Error::msg)?;
        python::attach(|py| Self::make_in(py, info, gym_id, params))
    }

    fn make_in(
        py: Python<'_>,
        info: &PythonInfo,
        gym_id: &str,
        params: &toml::Table,
    ) -> anyhow::Result<Self> {
        let id = format!("{PREFIX}{gym_id}");
        let gym = python::import(py, info, "gymnasium").map_err(anyhow::Error::msg)?;
        let np = python::import(py, info, "numpy").map_err(anyhow::Error::msg)?;
        if gym_id.starts_with("ALE/") {
            let ale = python::import(py, info, "ale_py").map_err(anyhow::Error::msg)?;
            gym.call_method1("register_envs", (ale,))?;
        }
        let mut params = params.clone();
        let atari = match params.remove(ATARI) {
            None => false,
            Some(toml::Value::Boolean(b)) => b,
            Some(other) => anyhow::bail!(
                "parameter `{ATARI}` must be true or false, got {} `{other}`",
                other.type_str()
            ),
        };
        if atari {
            anyhow::ensure!(
                gym_id.starts_with("ALE/"),
                "`{ATARI} = true` is the Atari preprocessing, for `gym:ALE/<game>` ids; `{id}` \
                 is not one"
            );
            // AtariPreprocessing does the frame skipping itself and refuses a base env that
            // skips frames too.
            match params.get("frameskip") {
                None => {
                    params.insert("frameskip".into(), toml::Value::Integer(1));
                }
                Some(toml::Value::Integer(1)) => {}
                Some(other) => anyhow::bail!(
                    "`{ATARI} = true` skips 4 frames itself and needs `frameskip = 1` (the \
                     default with it), got `frameskip = {other}`"
                ),
            }
        }
        let package_error = |e: PyErr, what: &str| match missing_package_in(py, &e) {
            Some((package, detail)) => {
                anyhow::anyhow!(missing_package_message(&package, info, &detail))
            }
            None => anyhow::anyhow!("{what} failed: {e}"),
        };
        let mut env = gym
            .call_method("make", (gym_id,), Some(&kwargs(py, &params)?))
            .map_err(|e| package_error(e, &format!("gymnasium.make({gym_id:?})")))?;
        if atari {
            let wrappers = gym.getattr("wrappers")?;
            let kw = PyDict::new(py);
            kw.set_item("frame_skip", 4)?;
            kw.set_item("screen_size", 84)?;
            kw.set_item("grayscale_obs", true)?;
            kw.set_item("scale_obs", true)?;
            env = wrappers
                .call_method("AtariPreprocessing", (env,), Some(&kw))
                .map_err(|e| package_error(e, "gymnasium.wrappers.AtariPreprocessing"))?;
            env = wrappers
                .call_method1("FrameStackObservation", (env, ATARI_FRAME_STACK))
                .map_err(|e| package_error(e, "gymnasium.wrappers.FrameStackObservation"))?;
        }
        let space = env.getattr("action_space")?;
        let discrete = gym.getattr("spaces")?.getattr("Discrete")?;
        if !space.is_instance(&discrete)? {
            let _ = env.call_method0("close");
            anyhow::bail!(
                "`{id}` has the action space {}, but the gymnasium bridge supports only \
                 Discrete action spaces",
                space.repr()?
            );
        }
        let num_actions: usize = space.getattr("n")?.extract()?;
        let action_start: i64 = space.getattr("start")?.extract()?;
        let shape = env.getattr("observation_space")?.getattr("shape")?;
        let dims: Vec<usize> = shape
            .extract()
            .map_err(|_| anyhow::anyhow!("`{id}` has an observation space without a shape"))?;
        let float32 = np.getattr("float32")?;
        let as_f32 = py
            .eval(
                c"lambda np, t: (lambda x: np.ascontiguousarray(x, dtype=t).reshape(-1))",
                None,
                None,
            )?
            .call1((np, float32))?;
        Ok(Self {
            id,
            shape: dims.clone(),
            step: env.getattr("step")?.unbind(),
            reset: env.getattr("reset")?.unbind(),
            env: env.unbind(),
            as_f32: as_f32.unbind(),
            action_start,
            num_actions,
            obs: vec![0.0; dims.iter().product()],
        })
    }

    /// The gymnasium environment object (e.g. for an expert that reads it).
    pub fn py_env(&self) -> &Py<PyAny> {
        &self.env
    }

    fn read_observation(&mut self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> anyhow::Result<()> {
        if let Ok(buf) = PyBuffer::<f32>::get(obs) {
            if buf.item_count() == self.obs.len() && buf.is_c_contiguous() {
                buf.copy_to_slice(py, &mut self.obs)?;
                return Ok(());
            }
        }
        // Not a contiguous float32 array (e.g. float64 or uint8): convert, then copy.
        let flat = self.as_f32.bind(py).call1((obs,))?;
        let buf = PyBuffer::<f32>::get(&flat)?;
        anyhow::ensure!(
            buf.item_count() == self.obs.len(),
            "`{}` returned an observation of {} values, its observation space has {}",
            self.id,
            buf.item_count(),
            self.obs.len()
        );
        buf.copy_to_slice(py, &mut self.obs)?;
        Ok(())
    }
}

impl Env for GymEnv {
    fn id(&self) -> &str {
        &self.id
    }

    fn observation_dim(&self) -> usize {
        self.obs.len()
    }

    fn observation_shape(&self) -> Vec<usize> {
        self.shape.clone()
    }

    fn num_actions(&self) -> usize {
        self.num_actions
    }

    fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        python::attach(|py| {
            let kw = PyDict::new(py);
            kw.set_item("seed", seed)?;
            let out = self.reset.bind(py).call((), Some(&kw))?;
            let out = out.cast::<PyTuple>().map_err(PyErr::from)?;
            self.read_observation(py, &out.get_item(0)?)
        })
        .map_err(|e| e.context(format!("{}: reset", self.id)))
    }

    fn step(&mut self, action: u32) -> anyhow::Result<StepOutcome> {
        anyhow::ensure!(
            (action as usize) < self.num_actions,
            "{}: action {action} out of range 0..{}",
            self.id,
            self.num_actions
        );
        python::attach(|py| {
            let out = self
                .step
                .bind(py)
                .call1((i64::from(action) + self.action_start,))?;
            let out = out.cast::<PyTuple>().map_err(PyErr::from)?;
            self.read_observation(py, &out.get_item(0)?)?;
            Ok(StepOutcome {
                reward: out.get_item(1)?.extract()?,
                terminated: out.get_item(2)?.is_truthy()?,
                truncated: out.get_item(3)?.is_truthy()?,
            })
        })
        .map_err(|e: anyhow::Error| e.context(format!("{}: step", self.id)))
    }

    fn observation(&self) -> &[f32] {
        &self.obs
    }
}

impl Drop for GymEnv {
    fn drop(&mut self) {
        python::attach(|py| {
            let _ = self.env.bind(py).call_method0("close");
        });
    }
}
