//! CIL's network (Codevilla et al. 2018; the paper's Fig. 22 b): an image module `I(i)` and a
//! measurement module `M(m)` whose outputs, side by side, are the joint features
//! `J = ⟨I(i), M(m)⟩`; on `J`, one action branch `A^k` per command (steer and acceleration)
//! and the command-correction module `C_ω(J)` (the command's logits), the **target model**
//! USN trains (method §6). Each module is a [`Network`]; the branches and `C_ω` continue the
//! graph of `J` ([`Network::forward_from`]), so the action loss and `C_ω`'s loss both reach
//! the image and measurement modules.
//!
//! Inputs are *joint rows*: the image's values followed by the (standardised) measurements,
//! which is also what the model takes as a [`TargetModel`] (so MC dropout and whole-set
//! estimators run it on the same rows). Given states alone (as `usn study` passes them), it
//! takes the measurements at their training mean.

use crate::params::CilParams;
use usn_core::model::TargetModel;
use usn_core::nn::{argmax, softmax_rows, Architecture, Logits, Network, Parameters};
use usn_core::rng::derive_seed;

/// The networks of one CIL model and the layout of its inputs.
#[derive(Clone, Debug)]
pub struct CilModel {
    /// `I`: image → features.
    pub image: Network,
    /// `M`: measurements → features.
    pub measurement: Network,
    /// `C_ω`: `J` → command logits.
    pub command: Network,
    /// `A^k`: `J` → (steer, acceleration), one per branch.
    pub branches: Vec<Network>,
    image_dim: usize,
    measurement_dim: usize,
    num_commands: usize,
}

/// One forward pass with its graph recorded.
pub struct Taped {
    /// `C_ω`'s logits (`B × commands`).
    pub command: Logits,
    /// Each branch's outputs (`B × 2`).
    pub branches: Vec<Logits>,
}

impl CilModel {
    /// A model for images of `shape` (or flat states), `measurement_dim` measurements,
    /// `num_commands` commands and `branches` action branches, from `seed`.
    pub fn build(
        p: &CilParams,
        shape: &[usize],
        measurement_dim: usize,
        num_commands: usize,
        branches: usize,
        seed: u64,
    ) -> Result<Self, String> {
        let conv = p.conv_specs();
        let input_shape = if conv.is_empty() {
            vec![shape.iter().product()]
        } else {
            shape.to_vec()
        };
        let image = Network::build(
            &Architecture {
                input_shape,
                conv,
                hidden: Vec::new(),
                outputs: p.image_features,
                dropout: 0.0,
            },
            derive_seed(seed, &["cil", "image"]),
        )?;
        let mut sizes = vec![measurement_dim];
        sizes.extend(&p.measurement_hidden);
        sizes.push(p.measurement_features);
        let measurement = Network::build(
            &Architecture::mlp(&sizes, p.dropout),
            derive_seed(seed, &["cil", "measurement"]),
        )?;
        let joint = p.image_features + p.measurement_features;
        let head = |hidden: &[usize], outputs: usize, name: &str| {
            let mut sizes = vec![joint];
            sizes.extend(hidden);
            sizes.push(outputs);
            Network::build(
                &Architecture::mlp(&sizes, p.dropout),
                derive_seed(seed, &["cil", name]),
            )
        };
        let command = head(&p.command_hidden, num_commands, "command")?;
        let branches = (0..branches)
            .map(|k| head(&p.branch_hidden, 2, &format!("branch{k}")))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            image_dim: image.input_dim(),
            image,
            measurement,
            command,
            branches,
            measurement_dim,
            num_commands,
        })
    }

    /// Values per joint row (image, then measurements).
    pub fn row_dim(&self) -> usize {
        self.image_dim + self.measurement_dim
    }

    /// Number of commands.
    pub fn num_commands(&self) -> usize {
        self.num_commands
    }

    /// Images and measurements of `n` rows: joint rows, or states alone (what callers outside
    /// the learner, such as `usn study`, pass), which get the measurements' training mean
    /// (0 after standardisation).
    fn split(&self, rows: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        if rows.len() == n * self.image_dim && self.measurement_dim > 0 {
            return (rows.to_vec(), vec![0.0; n * self.measurement_dim]);
        }
        assert_eq!(
            rows.len(),
            n * self.row_dim(),
            "joint rows of another width"
        );
        let mut images = Vec::with_capacity(n * self.image_dim);
        let mut meas = Vec::with_capacity(n * self.measurement_dim);
        for row in rows.chunks(self.row_dim()) {
            images.extend_from_slice(&row[..self.image_dim]);
            meas.extend_from_slice(&row[self.image_dim..]);
        }
        (images, meas)
    }

    /// Forward `n` joint rows recording the graph (dropout when `dropout`).
    pub fn forward_taped(&self, rows: &[f32], n: usize, dropout: bool) -> Taped {
        let (images, meas) = self.split(rows, n);
        let j = self
            .image
            .forward_taped(&images, n, dropout)
            .concat(self.measurement.forward_taped(&meas, n, dropout));
        let (for_command, rest) = j.fork();
        let command = self.command.forward_from(for_command, dropout);
        let mut rest = Some(rest);
        let mut branches = Vec::with_capacity(self.branches.len());
        for (k, b) in self.branches.iter().enumerate() {
            let shared = rest.take().expect("a handle on J for every branch");
            let input = if k + 1 == self.branches.len() {
                shared
            } else {
                let (mine, others) = shared.fork();
                rest = Some(others);
                mine
            };
            branches.push(b.forward_from(input, dropout));
        }
        Taped { command, branches }
    }

    /// `J` of `n` joint rows, without a graph.
    fn joint(&self, rows: &[f32], n: usize, stochastic: bool) -> Vec<f32> {
        let (images, meas) = self.split(rows, n);
        let a = self.image.logits(&images, n, stochastic);
        let b = self.measurement.logits(&meas, n, stochastic);
        let (fa, fb) = (a.len() / n.max(1), b.len() / n.max(1));
        let mut j = Vec::with_capacity(a.len() + b.len());
        for i in 0..n {
            j.extend_from_slice(&a[i * fa..(i + 1) * fa]);
            j.extend_from_slice(&b[i * fb..(i + 1) * fb]);
        }
        j
    }

    /// `C_ω`'s logits and every branch's outputs of `n` joint rows (no graph, no dropout).
    pub fn predict(&self, rows: &[f32], n: usize) -> (Vec<f32>, Vec<Vec<f32>>) {
        let j = self.joint(rows, n, false);
        let command = self.command.logits(&j, n, false);
        let branches = self
            .branches
            .iter()
            .map(|b| b.logits(&j, n, false))
            .collect();
        (command, branches)
    }

    /// The corrected command `ĉ = argmax C_ω` of each row of `command_logits`.
    pub fn corrected(&self, command_logits: &[f32]) -> Vec<u32> {
        command_logits
            .chunks(self.num_commands)
            .map(|row| argmax(row) as u32)
            .collect()
    }

    /// Every network, for an optimiser (image, measurement, command, branches).
    pub fn parameter_sets(&mut self) -> Vec<&mut dyn Parameters> {
        let mut out: Vec<&mut dyn Parameters> =
            vec![&mut self.image, &mut self.measurement, &mut self.command];
        out.extend(self.branches.iter_mut().map(|b| b as &mut dyn Parameters));
        out
    }

    /// Every network, read-only, in [`CilModel::parameter_sets`] order.
    pub fn networks(&self) -> Vec<&Network> {
        let mut out = vec![&self.image, &self.measurement, &self.command];
        out.extend(&self.branches);
        out
    }
}

impl TargetModel for CilModel {
    fn num_actions(&self) -> usize {
        self.num_commands
    }

    fn has_dropout(&self) -> bool {
        self.command.dropout() > 0.0
    }

    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        let j = self.joint(states, n, false);
        self.command.logits(&j, n, false)
    }

    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        let j = self.joint(states, n, true);
        softmax_rows(&self.command.logits(&j, n, true), self.num_commands)
    }
}
