//! Adam (Kingma & Ba 2015) with PyTorch's defaults and bias correction, over one
//! [`Network`] ([`Adam::new`], [`Adam::step`]) or over several parameter sets updated by one
//! step ([`Adam::for_sets`], [`Adam::step_sets`]; e.g. a Q-network and ICM's networks).
//!
//! The update runs as one fused loop over each parameter's values, in place (the dense
//! layers' and the torso's plain buffers, their gradients read where the back-propagation left
//! them), rather than as a chain of dfdx tensor ops: each dfdx op allocates a new tensor, and
//! the op-by-op version (14 ops per parameter) made Adam the larger part of a 64-sample
//! training step of the paper's MLP (see `benches/training_step.rs`).

use super::{Grads, Network};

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

/// A set of parameters an [`Adam`] updates: a [`Network`] or a [`super::MultiHead`].
/// (Sealed: its methods are internal.)
pub trait Parameters: sealed::ParameterSet {}

impl<T: sealed::ParameterSet + ?Sized> Parameters for T {}

pub(crate) mod sealed {
    use super::Grads;

    /// The internal side of [`super::Parameters`].
    pub trait ParameterSet {
        /// The set's identity in [`Grads`] (shared by clones).
        fn key(&self) -> u64;

        /// The number of values of every parameter tensor, in a fixed order (that of
        /// `named_parameters`).
        fn parameter_lens(&self) -> Vec<usize>;

        /// Calls `update(values, gradient)` on every parameter tensor in the order of
        /// [`ParameterSet::parameter_lens`], with its gradient in `grads`, and stores the
        /// updated values. The set must have taken part in the loss `grads` came from.
        fn update_parameters(&mut self, grads: &Grads, update: &mut dyn FnMut(&mut [f32], &[f32]));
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

/// Adam's state for one [`Network`] or for several parameter sets.
#[derive(Debug, Clone)]
pub struct Adam {
    cfg: AdamConfig,
    t: i32,
    /// Per parameter set, per parameter tensor (in `named_parameters` order).
    moments: Vec<Vec<Moments>>,
}

impl Adam {
    /// Zero moments for every parameter of `model`.
    pub fn new(model: &Network, cfg: AdamConfig) -> Self {
        Self::for_sets(&[model], cfg)
    }

    /// Zero moments for every parameter of every set of `sets`, updated together by
    /// [`Adam::step_sets`] (one step count, one learning rate), e.g.
    /// `Adam::for_sets(&[&q, &icm_features, &icm_inverse, &icm_forward], cfg)`.
    pub fn for_sets(sets: &[&dyn Parameters], cfg: AdamConfig) -> Self {
        let moments = sets
            .iter()
            .map(|s| s.parameter_lens().into_iter().map(Moments::zeros).collect())
            .collect();
        Self { cfg, t: 0, moments }
    }

    /// One update of every parameter of `model` from `grads`:
    /// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`, `θ ← θ − lr·m̂/(√v̂ + ε)` with
    /// `m̂ = m/(1−β₁ᵗ)`, `v̂ = v/(1−β₂ᵗ)`.
    ///
    /// # Panics
    /// If the optimiser was made for several sets, or for a network of other sizes, or if
    /// `model` took no part in the loss `grads` came from.
    pub fn step(&mut self, model: &mut Network, grads: &Grads) {
        self.step_sets(&mut [model], grads);
    }

    /// One update (as [`Adam::step`]) of every parameter of every set, `sets` in the order
    /// given to [`Adam::for_sets`], from the gradients of one loss (e.g. a sum of the sets'
    /// losses). A [`super::MultiHead`] head whose outputs did not reach the loss has a zero
    /// gradient (its moments decay; it moves only by its past momentum).
    ///
    /// # Panics
    /// If `sets` does not match the sets the optimiser was made for (number, sizes), or if
    /// a set took no part in the loss `grads` came from.
    pub fn step_sets(&mut self, sets: &mut [&mut dyn Parameters], grads: &Grads) {
        assert_eq!(
            sets.len(),
            self.moments.len(),
            "Adam was made for {} parameter sets, stepped with {}",
            self.moments.len(),
            sets.len()
        );
        for (i, set) in sets.iter().enumerate() {
            assert!(
                grads.has_set(set.key()),
                "gradients of another network: parameter set {i} took no part in the loss"
            );
        }
        self.t += 1;
        let c = Coefficients {
            cfg: self.cfg,
            m_scale: 1.0 / (1.0 - super::arith::powif(self.cfg.betas.0, self.t)),
            v_scale: 1.0 / (1.0 - super::arith::powif(self.cfg.betas.1, self.t)),
        };
        let moments = &mut self.moments;
        super::flush::region(|| {
            for (i, (set, moments)) in sets.iter_mut().zip(moments).enumerate() {
                let mut it = moments.iter_mut();
                set.update_parameters(grads, &mut |w, g| {
                    let mo = it.next().unwrap_or_else(|| {
                        panic!("parameter set {i} has more tensors than Adam's")
                    });
                    assert_eq!(
                        mo.m.len(),
                        w.len(),
                        "parameter set {i}: a tensor of another size"
                    );
                    update_values(w, g, mo, &c);
                });
                assert!(
                    it.next().is_none(),
                    "parameter set {i} has fewer tensors than Adam's"
                );
            }
        });
    }
}

struct Coefficients {
    cfg: AdamConfig,
    m_scale: f32,
    v_scale: f32,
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

impl sealed::ParameterSet for Network {
    fn key(&self) -> u64 {
        self.key
    }

    fn parameter_lens(&self) -> Vec<usize> {
        let torso = self.torso.iter().flat_map(|t| &t.layers);
        torso
            .flat_map(|c| [c.w.len(), c.b.len()])
            .chain(self.layers.iter().flat_map(|l| [l.w.len(), l.b.len()]))
            .collect()
    }

    fn update_parameters(&mut self, grads: &Grads, update: &mut dyn FnMut(&mut [f32], &[f32])) {
        if let Some(torso) = &mut self.torso {
            update_torso(torso, self.key, grads, update);
        }
        for layer in &mut self.layers {
            layer.update(grads, update);
        }
    }
}

/// Calls `update(values, gradient)` on every torso parameter (set `key`).
pub(crate) fn update_torso(
    torso: &mut std::sync::Arc<super::conv::Torso>,
    key: u64,
    grads: &Grads,
    update: &mut dyn FnMut(&mut [f32], &[f32]),
) {
    let g = grads
        .torso(key)
        .expect("no gradients for this network's convolutional torso");
    let layers = &mut std::sync::Arc::make_mut(torso).layers;
    assert_eq!(g.len(), layers.len(), "gradients of another torso");
    for (layer, (gw, gb)) in layers.iter_mut().zip(g) {
        update(&mut layer.w, gw);
        update(&mut layer.b, gb);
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
                let (w, b) = l.gradients(&grads);
                [w.to_vec(), b.to_vec()]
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

    fn two_sets() -> (Network, crate::nn::MultiHead) {
        use crate::nn::{HeadSpec, MultiHead, MultiHeadArchitecture};
        let net = Network::new(&[3, 4, 2], 0.0, 1);
        let arch = MultiHeadArchitecture {
            input_shape: vec![2],
            conv: Vec::new(),
            trunk: vec![3],
            heads: vec![
                HeadSpec::new("g", vec![], 2),
                HeadSpec::new("v", vec![2], 1),
            ],
            dropout: 0.0,
        };
        (net, MultiHead::build(&arch, 2).unwrap())
    }

    /// One loss over both sets: CE of the network, MSE of one head and the penalty of the
    /// other (step `k` uses batch `k`).
    fn joint_loss(net: &Network, heads: &crate::nn::MultiHead, k: usize) -> Grads {
        use crate::nn::{mse_loss, square_penalty, MseWeights};
        let s = k as f32;
        let x = [0.5 + s, -1.0, 0.3, -0.2 * s, 0.7, 1.1];
        let mut out = heads.forward_taped(&x[..4], 2, false);
        let loss = LossGraph::new(net.forward_taped(&x, 2, false), &[1, 0], PositiveKind::Ce)
            .finish(None)
            + 0.5 * mse_loss(out.take("v"), &[1.0, -s], MseWeights::default())
            + square_penalty(out.take("g"));
        loss.backward()
    }

    /// Known answer: the first step over two sets moves every parameter of both by
    /// lr·sign(g), as the first step over one does.
    #[test]
    fn first_step_over_two_sets_moves_each_parameter_by_lr_against_its_gradient() {
        use crate::nn::testutil::{gradients_of, TestParams};
        let (mut net, mut heads) = two_sets();
        let cfg = AdamConfig {
            lr: 0.01,
            ..AdamConfig::default()
        };
        let mut adam = Adam::for_sets(&[&net, &heads], cfg);
        let grads = joint_loss(&net, &heads, 0);
        let g = [gradients_of(&net, &grads), gradients_of(&heads, &grads)];
        let before = [net.params(), heads.params()];
        adam.step_sets(&mut [&mut net, &mut heads], &grads);
        let after = [net.params(), heads.params()];
        let mut moved = 0;
        for ((before, after), g) in before.iter().zip(&after).zip(&g) {
            for (((name, _, old), (_, _, new)), g) in before.iter().zip(after).zip(g) {
                for ((o, n), gi) in old.iter().zip(new).zip(g) {
                    let want = if *gi == 0.0 { 0.0 } else { -0.01 * gi.signum() };
                    assert!(
                        (n - o - want).abs() < 1e-6,
                        "{name}: moved {} for {gi}",
                        n - o
                    );
                    moved += usize::from(want != 0.0);
                }
            }
        }
        assert!(moved > 40, "only {moved} parameters had a gradient");
    }

    /// Three steps of one Adam over two sets are bit-identical to two Adams, one per set,
    /// stepped with the same gradients; `Adam::new`/`step` is the one-set case.
    #[test]
    fn two_sets_step_as_two_optimisers() {
        use crate::nn::testutil::TestParams;
        let (mut net, mut heads) = two_sets();
        let (mut net2, mut heads2) = (net.clone(), heads.clone());
        let cfg = AdamConfig {
            lr: 0.05,
            ..AdamConfig::default()
        };
        let mut joint = Adam::for_sets(&[&net, &heads], cfg);
        let mut alone = Adam::new(&net2, cfg);
        let mut alone_heads = Adam::for_sets(&[&heads2], cfg);
        for k in 0..3 {
            let grads = joint_loss(&net, &heads, k);
            joint.step_sets(&mut [&mut net, &mut heads], &grads);
            let grads = joint_loss(&net2, &heads2, k);
            alone.step(&mut net2, &grads);
            alone_heads.step_sets(&mut [&mut heads2], &grads);
        }
        assert_eq!(net.params(), net2.params());
        assert_eq!(heads.params(), heads2.params());
        assert_ne!(net.params(), two_sets().0.params());
    }

    #[test]
    #[should_panic(expected = "made for 2 parameter sets, stepped with 1")]
    fn stepping_other_sets_panics() {
        let (mut net, heads) = two_sets();
        let grads = joint_loss(&net, &heads, 0);
        Adam::for_sets(&[&net, &heads], AdamConfig::default()).step_sets(&mut [&mut net], &grads);
    }

    #[test]
    #[should_panic(expected = "took no part in the loss")]
    fn a_set_outside_the_loss_panics() {
        let (mut net, _) = two_sets();
        let mut other = Network::new(&[3, 4, 2], 0.0, 1);
        let grads = LossGraph::new(
            net.forward_taped(&[0.1, 0.2, 0.3], 1, false),
            &[0],
            PositiveKind::Ce,
        )
        .finish(None)
        .backward();
        let mut adam = Adam::for_sets(&[&net, &other], AdamConfig::default());
        adam.step_sets(&mut [&mut net, &mut other], &grads);
    }
}
