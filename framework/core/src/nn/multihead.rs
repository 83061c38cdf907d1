//! Networks with one shared trunk and several named heads, with run-time sizes: an optional
//! convolutional torso (as a [`super::Network`]'s), dense trunk layers (`Linear → ReLU
//! (→ dropout)` each), then per head its own `Linear → ReLU (→ dropout)` hidden layers and a
//! linear output layer. E.g. GAIL's discriminator trunk `h` with a discriminator head `f_d`
//! and an auxiliary action head `f_l`; BCQ's Q-values and generative head `G` on one torso;
//! CIL's trunk with one action branch per command and a command head.
//!
//! [`MultiHead::forward_taped`] runs the trunk once and every head on its features; each
//! head's output is a [`Logits`] that every loss takes ([`super::LossGraph`],
//! [`super::td_huber_loss`], [`super::mse_loss`], [`super::square_penalty`]). The trunk's part
//! of the graph is shared by the heads: add the heads' losses and back-propagate the sum once,
//! and the gradients of all heads flow into the trunk.

use super::conv::{ConvSpec, Torso};
use super::loss_graph::{Pending, SharedPass};
use super::network::check_batch;
use super::network::torso_parameters;
use super::network::{check_input, dense_forward, dense_parameters, feature_len, image};
use super::network::{Dense, TorsoKind};
use super::values;
use super::{Device, Logits, Matrix};
use dfdx::tensor::{SplitTape, Tape as _, TensorFromVec, Trace};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One head of a [`MultiHeadArchitecture`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeadSpec {
    /// The head's name (unique in its network), by which its outputs are taken.
    pub name: String,
    /// Widths of the head's own hidden layers, after the trunk (empty: the output layer sits
    /// directly on the trunk's features).
    pub hidden: Vec<usize>,
    /// Number of outputs.
    pub outputs: usize,
}

impl HeadSpec {
    /// A head `name` with hidden widths `hidden` and `outputs` outputs.
    pub fn new(name: &str, hidden: Vec<usize>, outputs: usize) -> Self {
        Self {
            name: name.to_string(),
            hidden,
            outputs,
        }
    }
}

/// What a [`MultiHead`] looks like (stored in its checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MultiHeadArchitecture {
    /// The observation's shape: `[d]` for a vector; `[channels, height, width]` for images,
    /// which need a convolutional torso.
    pub input_shape: Vec<usize>,
    /// The convolutional torso, applied first (empty: none).
    pub conv: Vec<ConvSpec>,
    /// Widths of the shared dense trunk layers (each followed by a ReLU); empty: the heads
    /// sit directly on the torso's features (or on the observation).
    pub trunk: Vec<usize>,
    /// The heads, in order.
    pub heads: Vec<HeadSpec>,
    /// Dropout probability after each dense hidden layer (trunk and heads), in `[0, 1)`.
    pub dropout: f32,
}

impl MultiHeadArchitecture {
    /// The network for observations of `shape`: the torso `torso` chooses (see
    /// [`TorsoKind`]), then trunk layers of widths `trunk`, then `heads`.
    pub fn for_observations(
        torso: TorsoKind,
        shape: &[usize],
        trunk: Vec<usize>,
        heads: Vec<HeadSpec>,
        dropout: f32,
    ) -> Self {
        let (input_shape, conv) = torso.input_layout(shape);
        Self {
            input_shape,
            conv,
            trunk,
            heads,
            dropout,
        }
    }

    /// Number of input values (the product of `input_shape`).
    pub fn input_dim(&self) -> usize {
        self.input_shape.iter().product()
    }

    /// The trunk's dense sizes `[features, trunk…]` (its output width last), or why the
    /// architecture is impossible (a bad input, a zero width, no head, a repeated or empty
    /// head name, dropout outside `[0, 1)`).
    pub fn trunk_sizes(&self) -> Result<Vec<usize>, String> {
        check_input(&self.input_shape)?;
        if self.trunk.contains(&0) {
            return Err(format!("trunk widths must be ≥ 1, got {:?}", self.trunk));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(format!("dropout {} not in [0, 1)", self.dropout));
        }
        if self.heads.is_empty() {
            return Err("a multi-head network needs at least one head".to_string());
        }
        for (i, h) in self.heads.iter().enumerate() {
            if h.name.is_empty() {
                return Err(format!("head {i} has an empty name"));
            }
            if self.heads[..i].iter().any(|o| o.name == h.name) {
                return Err(format!("two heads are named {:?}", h.name));
            }
            if h.outputs == 0 || h.hidden.contains(&0) {
                return Err(format!(
                    "head {:?}: layer widths must be ≥ 1, got hidden {:?} and {} outputs",
                    h.name, h.hidden, h.outputs
                ));
            }
        }
        let mut sizes = vec![feature_len(&self.input_shape, &self.conv)?];
        sizes.extend(&self.trunk);
        Ok(sizes)
    }
}

/// One head's dense layers.
#[derive(Clone, Debug)]
struct Head {
    name: String,
    layers: Vec<Dense>,
}

/// A network with one trunk and several named heads (see the module documentation).
#[derive(Clone, Debug)]
pub struct MultiHead {
    dev: Device,
    torso: Option<Arc<Torso>>,
    trunk: Vec<Dense>,
    heads: Vec<Head>,
    arch: MultiHeadArchitecture,
    /// `[features, trunk…]`.
    trunk_sizes: Vec<usize>,
    /// The parameter set's identity in [`super::Grads`].
    key: u64,
}

/// Every head's outputs of one [`MultiHead::forward_taped`] pass, taken by name.
pub struct HeadOutputs {
    names: Vec<String>,
    outputs: Vec<Option<Logits>>,
}

impl HeadOutputs {
    /// The head names, in the network's order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Take head `name`'s outputs (`n × outputs`) for a loss.
    ///
    /// # Panics
    /// If there is no such head or its outputs were already taken.
    pub fn take(&mut self, name: &str) -> Logits {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no head {name:?} (heads: {:?})", self.names));
        self.outputs[i]
            .take()
            .unwrap_or_else(|| panic!("the outputs of head {name:?} were already taken"))
    }

    /// Every head's outputs not yet taken, in the network's order, with their names.
    pub fn into_vec(self) -> Vec<(String, Logits)> {
        self.names
            .into_iter()
            .zip(self.outputs)
            .filter_map(|(n, o)| o.map(|o| (n, o)))
            .collect()
    }
}

impl MultiHead {
    /// A network of `arch`, initialised like PyTorch's `Conv2d` and `Linear` (weights and
    /// biases uniform in `±1/√fan_in`) from `seed`: torso, trunk, then the heads in order. The
    /// dropout masks come from a device generator also derived from `seed`.
    pub fn build(arch: &MultiHeadArchitecture, seed: u64) -> Result<Self, String> {
        let trunk_sizes = arch.trunk_sizes()?;
        let dev = Device::seed_from_u64(crate::rng::derive_seed(seed, &["multihead", "dropout"]));
        let mut rng = crate::rng::derived_rng(seed, &["multihead", "init"]);
        let mut draw = |n: usize, bound: f32| {
            (0..n)
                .map(|_| rng.gen_range(-bound..bound))
                .collect::<Vec<f32>>()
        };
        let torso = match image(&arch.input_shape) {
            Some(image) if !arch.conv.is_empty() => {
                Some(Arc::new(Torso::new(image, &arch.conv, &mut draw)?))
            }
            _ => None,
        };
        let mut stack = |sizes: &[usize]| -> Vec<Dense> {
            sizes
                .windows(2)
                .map(|io| Dense::new((io[0], io[1]), &mut draw))
                .collect()
        };
        let trunk = stack(&trunk_sizes);
        let features = *trunk_sizes.last().expect("the trunk's input");
        let heads = arch
            .heads
            .iter()
            .map(|h| {
                let mut sizes = vec![features];
                sizes.extend(&h.hidden);
                sizes.push(h.outputs);
                Head {
                    name: h.name.clone(),
                    layers: stack(&sizes),
                }
            })
            .collect();
        Ok(Self {
            dev,
            torso,
            trunk,
            heads,
            arch: arch.clone(),
            trunk_sizes,
            key: super::new_parameter_key(),
        })
    }

    /// The architecture.
    pub fn architecture(&self) -> &MultiHeadArchitecture {
        &self.arch
    }

    /// Input length (values per observation).
    pub fn input_dim(&self) -> usize {
        self.arch.input_dim()
    }

    /// The head names, in order.
    pub fn head_names(&self) -> Vec<&str> {
        self.heads.iter().map(|h| h.name.as_str()).collect()
    }

    /// The position of head `name`, if there is one.
    pub fn head_index(&self, name: &str) -> Option<usize> {
        self.heads.iter().position(|h| h.name == name)
    }

    /// Output width of head `name`.
    ///
    /// # Panics
    /// If there is no such head.
    pub fn output_dim(&self, name: &str) -> usize {
        self.arch.heads[self.index(name)].outputs
    }

    fn index(&self, name: &str) -> usize {
        self.head_index(name)
            .unwrap_or_else(|| panic!("no head {name:?} (heads: {:?})", self.head_names()))
    }

    fn dropout(&self, on: bool) -> Option<f32> {
        let p = self.arch.dropout;
        (on && p > 0.0).then_some(p)
    }

    /// Forward a batch (row-major `n × input`) recording the graph for back-propagation:
    /// the trunk once, then every head on its features. Dropout is applied when
    /// `train_dropout` is true (and the model has dropout).
    ///
    /// The heads' outputs share the trunk's graph: the losses on several heads must be added
    /// (`a + b`) and back-propagated once; a head whose outputs reach no loss gets zero
    /// gradients.
    pub fn forward_taped(&self, states: &[f32], n: usize, train_dropout: bool) -> HeadOutputs {
        check_batch(states, n, self.input_dim());
        let (x, torso) = match &self.torso {
            None => (self.matrix(states.to_vec(), n), None),
            Some(torso) => {
                let (features, tape) = torso.forward_taped(states, n);
                let leaf = self.matrix(features, n);
                let graph = super::TorsoGraph {
                    torso: torso.clone(),
                    tape,
                    features: leaf.clone(),
                    key: self.key,
                };
                (leaf, Some(graph))
            }
        };
        let dropout = self.dropout(train_dropout);
        let h = dense_forward(
            x.leaky_traced(),
            &self.trunk,
            true,
            dropout,
            torso.is_some(),
        );
        let (h, mut tape) = h.split_tape();
        // Every head parameter gets a gradient, zero where the head's outputs reach no loss
        // (a no-op for those that got one).
        let heads: Vec<_> = self.head_layers().map(|l| (l.id, l.dims())).collect();
        tape.add_backward_op(move |_| {
            for &(id, dims) in &heads {
                super::dense::ParamGrads::with(id, dims, |_, _| ());
            }
            Ok(())
        });
        let pass = SharedPass::new(tape, Pending::network(self.key, torso));
        let outputs = self
            .heads
            .iter()
            .map(|head| {
                let y = dense_forward(h.clone().leaky_traced(), &head.layers, false, dropout, true);
                Some(Logits {
                    t: y,
                    pending: Pending::shared(&pass),
                })
            })
            .collect();
        HeadOutputs {
            names: self.heads.iter().map(|h| h.name.clone()).collect(),
            outputs,
        }
    }

    fn head_layers(&self) -> impl Iterator<Item = &Dense> {
        self.heads.iter().flat_map(|h| &h.layers)
    }

    /// Every head's outputs of a batch without recording a graph (row-major `n × outputs`
    /// each, in head order), the trunk run once; dropout active only if `stochastic`.
    pub fn outputs(&self, states: &[f32], n: usize, stochastic: bool) -> Vec<Vec<f32>> {
        let h = self.trunk_features(states, n, stochastic);
        let dropout = self.dropout(stochastic);
        self.heads
            .iter()
            .map(|head| {
                values(&dense_forward(
                    h.clone(),
                    &head.layers,
                    false,
                    dropout,
                    false,
                ))
            })
            .collect()
    }

    /// Head `name`'s outputs of a batch without recording a graph (row-major
    /// `n × outputs`); the other heads are not computed. Dropout active only if `stochastic`.
    ///
    /// # Panics
    /// If there is no such head.
    pub fn head_outputs(&self, name: &str, states: &[f32], n: usize, stochastic: bool) -> Vec<f32> {
        let head = &self.heads[self.index(name)];
        let h = self.trunk_features(states, n, stochastic);
        values(&dense_forward(
            h,
            &head.layers,
            false,
            self.dropout(stochastic),
            false,
        ))
    }

    fn trunk_features(&self, states: &[f32], n: usize, stochastic: bool) -> Matrix {
        check_batch(states, n, self.input_dim());
        let x = match &self.torso {
            None => self.matrix(states.to_vec(), n),
            Some(torso) => self.matrix(torso.forward(states, n), n),
        };
        dense_forward(x, &self.trunk, true, self.dropout(stochastic), false)
    }

    /// `n` rows of the trunk's input width.
    fn matrix(&self, values: Vec<f32>, n: usize) -> Matrix {
        self.dev.tensor_from_vec(values, (n, self.trunk_sizes[0]))
    }

    /// Every parameter as `(name, shape, values)`, in a fixed order: `conv{i}.weight`,
    /// `conv{i}.bias` for the torso, `trunk{i}.weight`, `trunk{i}.bias`, then per head
    /// `head.{name}.layer{i}.weight`, `head.{name}.layer{i}.bias`; used by checkpoints.
    pub fn named_parameters(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let mut out = Vec::new();
        if let Some(torso) = &self.torso {
            torso_parameters(torso, &mut out);
        }
        dense_parameters(&self.trunk, "trunk", &mut out);
        for h in &self.heads {
            dense_parameters(&h.layers, &format!("head.{}.layer", h.name), &mut out);
        }
        out
    }

    /// Replace every parameter from values in [`MultiHead::named_parameters`] order and
    /// shapes.
    pub(crate) fn set_parameters(&mut self, values: Vec<Vec<f32>>) {
        let mut it = values.into_iter();
        if let Some(torso) = &mut self.torso {
            for c in &mut Arc::make_mut(torso).layers {
                c.w = it.next().expect("filters");
                c.b = it.next().expect("bias");
            }
        }
        let layers = self
            .trunk
            .iter_mut()
            .chain(self.heads.iter_mut().flat_map(|h| &mut h.layers));
        for l in layers {
            l.set(it.next().expect("weight"), it.next().expect("bias"));
        }
    }
}

impl super::adam::sealed::ParameterSet for MultiHead {
    fn key(&self) -> u64 {
        self.key
    }

    fn parameter_lens(&self) -> Vec<usize> {
        self.named_parameters()
            .iter()
            .map(|(_, _, v)| v.len())
            .collect()
    }

    fn update_parameters(
        &mut self,
        grads: &super::Grads,
        update: &mut dyn FnMut(&mut [f32], &[f32]),
    ) {
        if let Some(torso) = &mut self.torso {
            super::adam::update_torso(torso, self.key, grads, update);
        }
        let layers = self
            .trunk
            .iter_mut()
            .chain(self.heads.iter_mut().flat_map(|h| &mut h.layers));
        for l in layers {
            l.update(grads, update);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testutil::{all, check_gradients, gradients_of, some};
    use crate::nn::{
        mse_loss, square_penalty, td_huber_loss, Adam, AdamConfig, Loss, LossGraph, MseWeights,
        PositiveKind,
    };

    fn dense_arch() -> MultiHeadArchitecture {
        MultiHeadArchitecture {
            input_shape: vec![5],
            conv: Vec::new(),
            trunk: vec![6, 5],
            heads: vec![
                HeadSpec::new("a", vec![4], 3),
                HeadSpec::new("b", vec![], 2),
            ],
            dropout: 0.0,
        }
    }

    fn inputs(n: usize, d: usize, phase: f32) -> Vec<f32> {
        (0..n * d)
            .map(|i| ((i as f32) * 0.73 + phase).sin())
            .collect()
    }

    /// CE with USN's negative term on head `a`, 0.7 × weighted MSE on head `b` and
    /// 0.1 × mean(z²) of head `a`'s logits (a fork of them), all from one trunk pass, plus
    /// 0.5 × CE on head `a` of a second pass (another batch): every parameter's gradient,
    /// trunk and heads, against central finite differences.
    #[test]
    fn summed_multi_head_loss_gradients_match_finite_differences() {
        let net = MultiHead::build(&dense_arch(), 3).unwrap();
        let (x1, x2) = (inputs(4, 5, 0.0), inputs(3, 5, 1.0));
        let labels = [0u32, 2, 1, 2];
        let mut negative = vec![0.0f32; 12];
        negative[1] = 0.5;
        negative[2] = 0.5;
        negative[9] = 1.0;
        let targets: Vec<f32> = (0..8).map(|i| ((i as f32) * 0.4).cos()).collect();
        let (columns, rows) = ([1.0f32, 0.3], [1.0f32, 0.0, 2.0, 1.0]);
        let loss = |m: &MultiHead| -> Loss {
            let mut out = m.forward_taped(&x1, 4, false);
            let (a, a_again) = out.take("a").fork();
            let ce = LossGraph::new(a, &labels, PositiveKind::Ce).finish(Some((&negative, 0.8)));
            let weights = MseWeights {
                columns: Some(&columns),
                rows: Some(&rows),
            };
            let mse = mse_loss(out.take("b"), &targets, weights);
            let mut second = m.forward_taped(&x2, 3, false);
            let ce2 = LossGraph::new(second.take("a"), &[1, 1, 0], PositiveKind::Ce).finish(None);
            ce + 0.7 * mse + 0.1 * square_penalty(a_again) + ce2 * 0.5
        };
        let checked = check_gradients(&net, loss, 1e-3, 2e-3, all);
        assert_eq!(
            checked,
            (5 * 6 + 6) + (6 * 5 + 5) + (5 * 4 + 4 + 4 * 3 + 3) + (5 * 2 + 2)
        );
    }

    /// A convolutional torso under the trunk: CE on one head + MSE on the other + the
    /// penalty, against finite differences in torso, trunk and head parameters.
    #[test]
    fn torso_gradients_through_two_heads_match_finite_differences() {
        let arch = MultiHeadArchitecture {
            input_shape: vec![2, 8, 8],
            conv: crate::nn::testutil::small_torso(),
            trunk: vec![6],
            heads: vec![
                HeadSpec::new("q", vec![], 3),
                HeadSpec::new("g", vec![4], 3),
            ],
            dropout: 0.0,
        };
        let net = MultiHead::build(&arch, 4).unwrap();
        assert_eq!(net.trunk_sizes, [12, 6]);
        // (With phase 0.2 a torso ReLU sits at its kink for conv0.weight[30].)
        let x = inputs(3, 128, 0.9);
        let targets = [0.5f32, -1.0, 2.0];
        let loss = |m: &MultiHead| -> Loss {
            let mut out = m.forward_taped(&x, 3, false);
            let (g, g_again) = out.take("g").fork();
            LossGraph::new(g, &[0, 2, 1], PositiveKind::Ce).finish(None)
                + td_huber_loss(out.take("q"), &[1, 0, 2], &targets)
                + 1e-2 * square_penalty(g_again)
        };
        check_gradients(&net, loss, 1e-3, 2e-3, some);
    }

    /// The taped forward, the untaped one and the one-head one give the same values; the
    /// outputs are taken by name.
    #[test]
    fn forward_passes_agree() {
        let net = MultiHead::build(&dense_arch(), 1).unwrap();
        let x = inputs(3, 5, 0.5);
        let untaped = net.outputs(&x, 3, false);
        let mut out = net.forward_taped(&x, 3, false);
        assert_eq!(out.names(), ["a", "b"]);
        let b = out.take("b");
        assert_eq!(b.shape(), (3, 2));
        assert_eq!(b.values(), untaped[1]);
        let rest = out.into_vec();
        assert_eq!(rest.len(), 1);
        assert_eq!(rest[0].0, "a");
        assert_eq!(rest[0].1.values(), untaped[0]);
        assert_eq!(net.head_outputs("a", &x, 3, false), untaped[0]);
        assert_eq!((net.output_dim("a"), net.output_dim("b")), (3, 2));
        assert_eq!(net.head_index("b"), Some(1));
    }

    /// A head whose outputs reach no loss gets zero gradients (so a first Adam step leaves it
    /// where it is) while the trunk and the used head move.
    #[test]
    fn an_unused_head_gets_zero_gradients() {
        let mut net = MultiHead::build(&dense_arch(), 2).unwrap();
        let x = inputs(4, 5, 0.0);
        let mut out = net.forward_taped(&x, 4, false);
        let grads = mse_loss(out.take("b"), &[0.0; 8], MseWeights::default()).backward();
        drop(out);
        let before = net.named_parameters();
        let g = gradients_of(&net, &grads);
        for ((name, _, _), g) in before.iter().zip(&g) {
            let zero = g.iter().all(|&v| v == 0.0);
            assert_eq!(zero, name.starts_with("head.a."), "{name}: {g:?}");
        }
        let mut adam = Adam::for_sets(&[&net], AdamConfig::default());
        adam.step_sets(&mut [&mut net], &grads);
        for ((name, _, old), (_, _, new)) in before.iter().zip(net.named_parameters()) {
            assert_eq!(old == &new, name.starts_with("head.a."), "{name}");
        }
    }

    /// Back-propagating the losses of two heads of one pass one after the other would give
    /// the second no trunk gradient: it panics instead.
    #[test]
    #[should_panic(expected = "already back-propagated")]
    fn separate_backward_passes_through_one_trunk_panic() {
        let net = MultiHead::build(&dense_arch(), 2).unwrap();
        let mut out = net.forward_taped(&inputs(2, 5, 0.0), 2, false);
        let a = LossGraph::new(out.take("a"), &[0, 1], PositiveKind::Ce).finish(None);
        let b = square_penalty(out.take("b"));
        let _ = a.backward();
        let _ = b.backward();
    }

    #[test]
    fn impossible_architectures_are_refused() {
        let mut arch = dense_arch();
        arch.heads[1].name = "a".into();
        assert!(MultiHead::build(&arch, 0)
            .unwrap_err()
            .contains("two heads"));
        arch.heads.clear();
        assert!(MultiHead::build(&arch, 0)
            .unwrap_err()
            .contains("at least one"));
        let mut arch = dense_arch();
        arch.heads[0].outputs = 0;
        assert!(MultiHead::build(&arch, 0).is_err());
        let mut arch = dense_arch();
        arch.conv = crate::nn::NATURE_CNN.to_vec();
        assert!(MultiHead::build(&arch, 0)
            .unwrap_err()
            .contains("image observations"));
        let arch = MultiHeadArchitecture::for_observations(
            TorsoKind::Auto,
            &[4, 84, 84],
            vec![512],
            vec![HeadSpec::new("q", vec![], 6)],
            0.0,
        );
        assert_eq!(arch.trunk_sizes().unwrap(), [3136, 512]);
    }

    /// Without a trunk layer the heads sit on the observation; dropout in the untaped
    /// forward only when asked.
    #[test]
    fn heads_on_the_observation_and_dropout() {
        let arch = MultiHeadArchitecture {
            input_shape: vec![3],
            conv: Vec::new(),
            trunk: Vec::new(),
            heads: vec![
                HeadSpec::new("x", vec![8], 2),
                HeadSpec::new("y", vec![], 1),
            ],
            dropout: 0.5,
        };
        let net = MultiHead::build(&arch, 9).unwrap();
        let x = [0.3f32, -0.2, 0.9];
        assert_eq!(net.outputs(&x, 1, false), net.outputs(&x, 1, false));
        let draws: Vec<Vec<f32>> = (0..8).map(|_| net.head_outputs("x", &x, 1, true)).collect();
        assert!(
            draws.iter().any(|d| d != &draws[0]),
            "dropout never changed the output"
        );
        let no_dropout = MultiHead::build(
            &MultiHeadArchitecture {
                dropout: 0.0,
                ..arch
            },
            9,
        )
        .unwrap();
        check_gradients(
            &no_dropout,
            |m| {
                let mut out = m.forward_taped(&x, 1, false);
                mse_loss(out.take("y"), &[0.5], MseWeights::default())
                    + LossGraph::new(out.take("x"), &[1], PositiveKind::Gce { q: 0.7 }).finish(None)
            },
            1e-3,
            2e-3,
            all,
        );
    }
}
