//! Adam (Kingma & Ba 2015) with PyTorch's defaults and bias correction.
//!
//! The update runs as one fused loop over each parameter's values (read from and written back
//! to the dfdx tensors) rather than as a chain of dfdx tensor ops: each dfdx op allocates a
//! new tensor, and the op-by-op version (14 ops per parameter) made Adam the larger part of
//! a 64-sample training step of the paper's MLP (see `benches/training_step.rs`).

use super::{Grads, Network};
use dfdx::shapes::{HasShape, Shape};
use dfdx::tensor::{Cpu, Tensor};

/// Adam's hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f32,
    /// Decay rates of the first and second moment estimates.
    pub betas: (f32, f32),
    /// Added to the root of the second moment.
    pub eps: f32,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            betas: (0.9, 0.999),
            eps: 1e-8,
        }
    }
}

/// First and second moment estimates of one parameter tensor.
#[derive(Debug, Clone)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Moments {
    fn zeros(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }
}

/// Adam's state for one [`Network`].
#[derive(Debug, Clone)]
pub struct Adam {
    cfg: AdamConfig,
    t: i32,
    /// Per layer, torso first: (weight moments, bias moments).
    moments: Vec<(Moments, Moments)>,
}

impl Adam {
    /// Zero moments for every parameter of `model`.
    pub fn new(model: &Network, cfg: AdamConfig) -> Self {
        let pair = |w: usize, b: usize| (Moments::zeros(w), Moments::zeros(b));
        let moments = model
            .torso
            .iter()
            .flat_map(|t| &t.layers)
            .map(|c| pair(c.w.len(), c.b.len()))
            .chain(
                model
                    .layers
                    .iter()
                    .map(|l| pair(l.w.shape().num_elements(), l.b.shape().num_elements())),
            )
            .collect();
        Self { cfg, t: 0, moments }
    }

    /// One update of every parameter of `model` from `grads`:
    /// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr·m̂/(√v̂ + ε)` with
    /// `m̂ = m/(1−β₁ᵗ)`, `v̂ = v/(1−β₂ᵗ)`.
    pub fn step(&mut self, model: &mut Network, grads: &Grads) {
        self.t += 1;
        let c = Coefficients {
            cfg: self.cfg,
            m_scale: 1.0 / (1.0 - self.cfg.betas.0.powi(self.t)),
            v_scale: 1.0 / (1.0 - self.cfg.betas.1.powi(self.t)),
        };
        let torso_layers = model.torso.as_ref().map_or(0, |t| t.layers.len());
        let (torso_moments, dense) = self.moments.split_at_mut(torso_layers);
        if let Some(torso) = &mut model.torso {
            assert_eq!(
                grads.torso.len(),
                torso_layers,
                "gradients of another network"
            );
            let layers = &mut std::sync::Arc::make_mut(torso).layers;
            for ((layer, (wm, bm)), (gw, gb)) in
                layers.iter_mut().zip(torso_moments).zip(&grads.torso)
            {
                update_values(&mut layer.w, gw, wm, &c);
                update_values(&mut layer.b, gb, bm, &c);
            }
        }
        for (layer, (wm, bm)) in model.layers.iter_mut().zip(dense) {
            update(&mut layer.w, grads, wm, &c);
            update(&mut layer.b, grads, bm, &c);
        }
    }
}

struct Coefficients {
    cfg: AdamConfig,
    m_scale: f32,
    v_scale: f32,
}

fn update<S: Shape>(
    p: &mut Tensor<S, f32, Cpu>,
    grads: &Grads,
    mo: &mut Moments,
    c: &Coefficients,
) {
    let g = grads.dense.get(p).as_vec();
    let mut w = p.as_vec();
    update_values(&mut w, &g, mo, c);
    p.copy_from(&w);
}

fn update_values(w: &mut [f32], g: &[f32], mo: &mut Moments, c: &Coefficients) {
    let (b1, b2) = c.cfg.betas;
    assert_eq!(w.len(), g.len());
    for (((wi, gi), mi), vi) in w.iter_mut().zip(g).zip(&mut mo.m).zip(&mut mo.v) {
        *mi = b1 * *mi + (1.0 - b1) * gi;
        *vi = b2 * *vi + (1.0 - b2) * gi * gi;
        *wi -= c.cfg.lr * (*mi * c.m_scale) / ((*vi * c.v_scale).sqrt() + c.cfg.eps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{LossGraph, PositiveKind};

    /// The first Adam step moves every parameter by lr·sign(g) (m̂ = g, v̂ = g²), a
    /// known answer independent of the gradient's size.
    #[test]
    fn first_step_moves_each_parameter_by_lr_against_its_gradient() {
        let mut mlp = Network::new(&[2, 3, 2], 0.0, 4);
        let before = mlp.named_parameters();
        let grads = LossGraph::new(
            mlp.forward_taped(&[0.5, -1.0], 1, false),
            &[1],
            PositiveKind::Ce,
        )
        .finish(None)
        .backward();
        let g: Vec<Vec<f32>> = mlp
            .layers
            .iter()
            .flat_map(|l| {
                [
                    grads.dense.get(&l.w).as_vec(),
                    grads.dense.get(&l.b).as_vec(),
                ]
            })
            .collect();
        let mut adam = Adam::new(
            &mlp,
            AdamConfig {
                lr: 0.01,
                ..AdamConfig::default()
            },
        );
        adam.step(&mut mlp, &grads);
        for (((_, _, old), (_, _, new)), g) in before.iter().zip(mlp.named_parameters()).zip(g) {
            for ((o, n), gi) in old.iter().zip(&new).zip(&g) {
                let want = if gi.abs() < 1e-12 {
                    0.0
                } else {
                    -0.01 * gi.signum()
                };
                assert!(
                    (n - o - want).abs() < 1e-5,
                    "moved {} for gradient {gi}",
                    n - o
                );
            }
        }
    }
}
