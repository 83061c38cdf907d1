//! Adam (Kingma & Ba 2015) with PyTorch's defaults and bias correction, on dfdx tensor ops.

use super::{Grads, Mlp};
use dfdx::shapes::{HasShape, Shape};
use dfdx::tensor::{Cpu, Tensor, ZerosTensor};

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
        Self { lr: 1e-3, betas: (0.9, 0.999), eps: 1e-8 }
    }
}

type Moments<S> = (Tensor<S, f32, Cpu>, Tensor<S, f32, Cpu>);

/// Adam's state for one [`Mlp`].
#[derive(Debug, Clone)]
pub struct Adam {
    cfg: AdamConfig,
    t: i32,
    weights: Vec<Moments<(usize, usize)>>,
    biases: Vec<Moments<(usize,)>>,
}

impl Adam {
    /// Zero moments for every parameter of `model`.
    pub fn new(model: &Mlp, cfg: AdamConfig) -> Self {
        let dev = Cpu::default();
        let weights = model.layers.iter().map(|l| (dev.zeros_like(l.w.shape()), dev.zeros_like(l.w.shape()))).collect();
        let biases = model.layers.iter().map(|l| (dev.zeros_like(l.b.shape()), dev.zeros_like(l.b.shape()))).collect();
        Self { cfg, t: 0, weights, biases }
    }

    /// One update of every parameter of `model` from `grads`:
    /// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr·m̂/(√v̂ + ε)`.
    pub fn step(&mut self, model: &mut Mlp, grads: &Grads) {
        self.t += 1;
        let c = Coefficients {
            cfg: self.cfg,
            m_scale: 1.0 / (1.0 - self.cfg.betas.0.powi(self.t)),
            v_scale: 1.0 / (1.0 - self.cfg.betas.1.powi(self.t)),
        };
        for ((layer, wm), bm) in model.layers.iter_mut().zip(&mut self.weights).zip(&mut self.biases) {
            let gw = grads.0.get(&layer.w);
            let gb = grads.0.get(&layer.b);
            update(&mut layer.w, gw, wm, &c);
            update(&mut layer.b, gb, bm, &c);
        }
    }
}

struct Coefficients {
    cfg: AdamConfig,
    m_scale: f32,
    v_scale: f32,
}

fn update<S: Shape>(p: &mut Tensor<S, f32, Cpu>, g: Tensor<S, f32, Cpu>, (m, v): &mut Moments<S>, c: &Coefficients) {
    let (b1, b2) = c.cfg.betas;
    *m = m.clone() * b1 + g.clone() * (1.0 - b1);
    *v = v.clone() * b2 + g.square() * (1.0 - b2);
    let step = (m.clone() * c.m_scale) / ((v.clone() * c.v_scale).sqrt() + c.cfg.eps);
    *p = p.clone() - step * c.cfg.lr;
}
