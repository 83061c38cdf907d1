//! Experts from gymnasium itself: [`LunarLanderHeuristic`] calls
//! `gymnasium.envs.box2d.lunar_lander.heuristic`.

use crate::python::{self, missing_package_in, missing_package_message};
use pyo3::buffer::PyBuffer;
use pyo3::prelude::*;
use usn_core::policy::Policy;

/// gymnasium's LunarLander heuristic, `heuristic(env, s)`, as a [`Policy`] on observations.
///
/// The heuristic computes its action from the observation `s` alone; of `env` it reads only
/// `env.unwrapped.continuous` (gymnasium 1.x source), to choose between a discrete and a
/// continuous action. The expert therefore owns an environment object of its own, made like the
/// recipe's (`gymnasium.make("LunarLander-v3")`, never stepped), and needs no access to the
/// [`GymEnv`](crate::GymEnv) that produces the observations. The observation is written into a
/// persistent float32 numpy array, so the heuristic computes in float32 exactly as in gymnasium.
pub struct LunarLanderHeuristic {
    heuristic: Py<PyAny>,
    env: Py<PyAny>,
    obs: Py<PyAny>,
}

impl LunarLanderHeuristic {
    /// Import the heuristic and make its environment object.
    pub fn new() -> Result<Self, String> {
        let info = python::python()?;
        python::attach(|py| {
            let gym = python::import(py, info, "gymnasium")?;
            let np = python::import(py, info, "numpy")?;
            let module = python::import(py, info, "gymnasium.envs.box2d.lunar_lander")?;
            let err = |e: PyErr| match missing_package_in(py, &e) {
                Some((package, detail)) => missing_package_message(&package, info, &detail),
                None => format!("the LunarLander heuristic: {e}"),
            };
            let env = gym.call_method1("make", ("LunarLander-v3",)).map_err(err)?;
            let obs = np
                .call_method1("zeros", (8, np.getattr("float32").map_err(err)?))
                .map_err(err)?;
            Ok(Self {
                heuristic: module.getattr("heuristic").map_err(err)?.unbind(),
                env: env.unbind(),
                obs: obs.unbind(),
            })
        })
    }
}

impl Policy for LunarLanderHeuristic {
    fn act(&mut self, observation: &[f32]) -> u32 {
        python::attach(|py| -> PyResult<u32> {
            let obs = self.obs.bind(py);
            PyBuffer::<f32>::get(obs)?.copy_from_slice(py, observation)?;
            self.heuristic
                .bind(py)
                .call1((self.env.bind(py), obs))?
                .extract::<u32>()
        })
        .unwrap_or_else(|e| panic!("gymnasium's LunarLander heuristic failed: {e}"))
    }
}

impl Drop for LunarLanderHeuristic {
    fn drop(&mut self) {
        python::attach(|py| {
            let _ = self.env.bind(py).call_method0("close");
        });
    }
}
