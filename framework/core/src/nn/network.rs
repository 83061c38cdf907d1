//! The policy/value network with run-time sizes, its recorded passes on dfdx's tape: an
//! optional convolutional torso for image observations ([`super::conv`], e.g. the Nature-DQN
//! one), then `Linear → ReLU (→ dropout)` per hidden layer, then a linear output layer of
//! logits ([`super::dense`]). With no torso it is a multi-layer perceptron (the paper's 3 × 32
//! MLP).

use super::conv::{ConvSpec, Torso};
pub(crate) use super::dense::{dense_forward, Dense};
use super::loss_graph::Pending;
use super::{Device, Matrix};
use crate::policy::Policy;
use dfdx::tensor::{Tape, Tensor, TensorFromVec, Trace};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The hidden layers' non-linearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `max(0, x)`.
    Relu,
}

/// The part of a network before its dense layers, as recipes choose it (`torso = …`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TorsoKind {
    /// [`TorsoKind::NatureCnn`] for image observations (`[c, h, w]`), none for vectors.
    #[default]
    Auto,
    /// None: the flattened observation feeds the dense layers.
    Mlp,
    /// The Nature-DQN convolutions ([`super::NATURE_CNN`]); image observations only.
    NatureCnn,
}

/// Panic unless `states` holds `n` rows of `input_dim` values (a caller's bug, not user input).
pub(super) fn check_batch(states: &[f32], n: usize, input_dim: usize) {
    assert_eq!(
        states.len(),
        n * input_dim,
        "batch of {n} needs {} values",
        n * input_dim
    );
}

impl TorsoKind {
    /// Whether observations of `shape` get the Nature-DQN torso.
    pub fn is_cnn(self, shape: &[usize]) -> bool {
        match self {
            TorsoKind::Auto => shape.len() == 3,
            TorsoKind::Mlp => false,
            TorsoKind::NatureCnn => true,
        }
    }

    /// The network's input shape and convolutional torso for observations of `shape`: the
    /// shape itself and the Nature-DQN layers with a torso; without one, the observation is a
    /// flat vector, whatever its shape, and there are no convolutions.
    pub fn input_layout(self, shape: &[usize]) -> (Vec<usize>, Vec<ConvSpec>) {
        if self.is_cnn(shape) {
            (shape.to_vec(), super::NATURE_CNN.to_vec())
        } else {
            (vec![shape.iter().product()], Vec::new())
        }
    }
}

/// What a [`Network`] looks like (stored in its checkpoints).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Architecture {
    /// The observation's shape: `[d]` for a vector; `[channels, height, width]` for images,
    /// which need a convolutional torso.
    pub input_shape: Vec<usize>,
    /// The convolutional torso, applied first (empty: none).
    pub conv: Vec<ConvSpec>,
    /// Widths of the dense hidden layers.
    pub hidden: Vec<usize>,
    /// Number of outputs (logits).
    pub outputs: usize,
    /// Dropout probability after each dense hidden layer, in `[0, 1)`.
    pub dropout: f32,
}

impl Architecture {
    /// The network for observations of `shape` with `outputs` logits: the torso `torso`
    /// chooses (see [`TorsoKind`]), then dense layers of widths `hidden`.
    pub fn for_observations(
        torso: TorsoKind,
        shape: &[usize],
        hidden: Vec<usize>,
        outputs: usize,
        dropout: f32,
    ) -> Self {
        let (input_shape, conv) = torso.input_layout(shape);
        Self {
            input_shape,
            conv,
            hidden,
            outputs,
            dropout,
        }
    }

    /// An MLP with layer sizes `sizes = [input, hidden…, output]`.
    pub fn mlp(sizes: &[usize], dropout: f32) -> Self {
        let (input, output) = (sizes.first(), sizes.last());
        Self {
            input_shape: input.into_iter().copied().collect(),
            conv: Vec::new(),
            hidden: sizes[1.min(sizes.len())..sizes.len().saturating_sub(1)].to_vec(),
            outputs: output.copied().unwrap_or(0),
            dropout,
        }
    }

    /// Number of input values (the product of `input_shape`).
    pub fn input_dim(&self) -> usize {
        self.input_shape.iter().product()
    }

    /// The dense part's sizes `[features, hidden…, outputs]`, where `features` is the
    /// flattened torso output (or the input length without a torso); or why the architecture
    /// is impossible.
    pub fn dense_sizes(&self) -> Result<Vec<usize>, String> {
        check_input(&self.input_shape)?;
        if self.outputs == 0 || self.hidden.contains(&0) {
            return Err(format!(
                "layer widths must be ≥ 1, got hidden {:?} and {} outputs",
                self.hidden, self.outputs
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(format!("dropout {} not in [0, 1)", self.dropout));
        }
        let features = feature_len(&self.input_shape, &self.conv)?;
        let mut sizes = vec![features];
        sizes.extend(&self.hidden);
        sizes.push(self.outputs);
        Ok(sizes)
    }

    fn image(&self) -> Option<(usize, usize, usize)> {
        image(&self.input_shape)
    }
}

/// `(channels, height, width)` of an image-shaped input.
pub(crate) fn image(input_shape: &[usize]) -> Option<(usize, usize, usize)> {
    match input_shape[..] {
        [c, h, w] => Some((c, h, w)),
        _ => None,
    }
}

/// Whether `input_shape` is a possible observation shape (non-empty, no zero).
pub(crate) fn check_input(input_shape: &[usize]) -> Result<(), String> {
    if input_shape.is_empty() || input_shape.contains(&0) {
        return Err(format!("bad input shape {input_shape:?}"));
    }
    Ok(())
}

/// The number of values the dense layers see per observation of `input_shape`: the
/// flattened output of the torso `conv` (the input length without one); or why the input
/// cannot be used.
pub(crate) fn feature_len(input_shape: &[usize], conv: &[ConvSpec]) -> Result<usize, String> {
    check_input(input_shape)?;
    match (conv.is_empty(), image(input_shape)) {
        (true, _) => Ok(input_shape.iter().product()),
        (false, Some(image)) => {
            let (c, h, w) = *super::output_shapes(image, conv)?
                .last()
                .expect("a non-empty torso");
            Ok(c * h * w)
        }
        (false, None) => Err(format!(
            "a convolutional torso needs image observations (channels × height × width), but \
             the observations have the shape {input_shape:?}"
        )),
    }
}

/// Every parameter of a torso as `(name, shape, values)`: `conv{i}.weight`, `conv{i}.bias`.
pub(crate) fn torso_parameters(torso: &Torso, out: &mut Vec<(String, Vec<usize>, Vec<f32>)>) {
    for (i, c) in torso.layers.iter().enumerate() {
        out.push((format!("conv{i}.weight"), c.weight_shape(), c.w.clone()));
        out.push((format!("conv{i}.bias"), vec![c.b.len()], c.b.clone()));
    }
}

/// Every parameter of `layers` as `(name, shape, values)`: `{prefix}{i}.weight`,
/// `{prefix}{i}.bias`.
pub(crate) fn dense_parameters(
    layers: &[Dense],
    prefix: &str,
    out: &mut Vec<(String, Vec<usize>, Vec<f32>)>,
) {
    for (i, l) in layers.iter().enumerate() {
        let (fi, fo) = l.dims();
        out.push((format!("{prefix}{i}.weight"), vec![fi, fo], l.w.to_vec()));
        out.push((format!("{prefix}{i}.bias"), vec![fo], l.b.to_vec()));
    }
}

/// A classifier (or Q-network) producing logits: optional convolutional torso, dense layers.
#[derive(Clone, Debug)]
pub struct Network {
    dev: Device,
    /// The convolutional torso, shared with the tapes of recorded forward passes.
    pub(crate) torso: Option<Arc<Torso>>,
    pub(crate) layers: Vec<Dense>,
    arch: Architecture,
    sizes: Vec<usize>,
    /// The parameter set's identity in [`super::Grads`].
    pub(crate) key: u64,
}

impl Network {
    /// An MLP with layer sizes `sizes = [input, hidden…, output]` and dropout probability
    /// `dropout` after each hidden activation (0 = none); see [`Network::build`].
    ///
    /// # Panics
    /// On impossible sizes (an empty list, a zero width, dropout outside `[0, 1)`).
    pub fn new(sizes: &[usize], dropout: f32, seed: u64) -> Self {
        assert!(sizes.len() >= 2, "bad MLP sizes {sizes:?}");
        Self::build(&Architecture::mlp(sizes, dropout), seed)
            .unwrap_or_else(|e| panic!("bad MLP sizes {sizes:?}: {e}"))
    }

    /// A network of `arch`, initialised like PyTorch's `Conv2d` and `Linear` (weights and
    /// biases uniform in `±1/√fan_in`) from `seed`, torso first. The dropout masks come from
    /// a device generator also derived from `seed`.
    pub fn build(arch: &Architecture, seed: u64) -> Result<Self, String> {
        let sizes = arch.dense_sizes()?;
        let dev = Device::seed_from_u64(crate::rng::derive_seed(seed, &["mlp", "dropout"]));
        let mut rng = crate::rng::derived_rng(seed, &["mlp", "init"]);
        let mut draw = |n: usize, bound: f32| {
            (0..n)
                .map(|_| rng.gen_range(-bound..bound))
                .collect::<Vec<f32>>()
        };
        let torso = match arch.image() {
            Some(image) if !arch.conv.is_empty() => {
                Some(Arc::new(Torso::new(image, &arch.conv, &mut draw)?))
            }
            _ => None,
        };
        let layers = sizes
            .windows(2)
            .map(|io| Dense::new((io[0], io[1]), &mut draw))
            .collect();
        Ok(Self {
            dev,
            torso,
            layers,
            arch: arch.clone(),
            sizes,
            key: super::new_parameter_key(),
        })
    }

    /// Number of convolution layers before the dense part (0 for an MLP).
    pub fn torso_layers(&self) -> usize {
        self.torso.as_ref().map_or(0, |t| t.layers.len())
    }

    /// The architecture.
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    /// The dense part's sizes `[features, hidden…, output]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The dropout probability after each hidden layer.
    pub fn dropout(&self) -> f32 {
        self.arch.dropout
    }

    /// Input length (values per observation).
    pub fn input_dim(&self) -> usize {
        self.arch.input_dim()
    }

    /// Output width (number of logits).
    pub fn output_dim(&self) -> usize {
        self.arch.outputs
    }

    /// Forward a batch (row-major `n × input`) recording the graph for back-propagation.
    /// Dropout is applied when `train_dropout` is true (and the model has dropout).
    ///
    /// With a torso, the torso runs first (recording its own tape) and its features enter the
    /// dfdx graph as a leaf whose gradient [`super::Loss::backward`] hands back to the torso.
    pub fn forward_taped(&self, states: &[f32], n: usize, train_dropout: bool) -> super::Logits {
        check_batch(states, n, self.input_dim());
        match &self.torso {
            None => {
                let x = self.matrix(states.to_vec(), n).leaky_traced();
                super::Logits {
                    t: self.forward_dense(x, train_dropout, false),
                    pending: Pending::network(self.key, None),
                }
            }
            Some(torso) => {
                let (features, tape) = torso.forward_taped(states, n);
                let leaf = self.matrix(features, n);
                let logits = self.forward_dense(leaf.clone().leaky_traced(), train_dropout, true);
                let graph = super::TorsoGraph {
                    torso: torso.clone(),
                    tape,
                    features: leaf,
                    key: self.key,
                };
                super::Logits {
                    t: logits,
                    pending: Pending::network(self.key, Some(graph)),
                }
            }
        }
    }

    /// Continue the recorded graph of `input` (`B × input_dim`, e.g. another network's
    /// outputs, or their [`super::Logits::concat`]) through this network's dense layers:
    /// gradients of any loss on the result reach this network's parameters and, through
    /// `input`, whatever computed it. Dropout as in [`Network::forward_taped`].
    ///
    /// # Panics
    /// If the network has a convolutional torso, or `input` is not `input_dim` wide.
    pub fn forward_from(&self, input: super::Logits, train_dropout: bool) -> super::Logits {
        assert!(
            self.torso.is_none(),
            "forward_from continues a graph through dense layers; this network has a torso"
        );
        assert_eq!(
            input.shape().1,
            self.sizes[0],
            "an input of {} columns for a network of input width {}",
            input.shape().1,
            self.sizes[0]
        );
        let super::Logits { t, pending } = input;
        super::Logits {
            t: self.forward_dense(t, train_dropout, true),
            pending: pending.merge(Pending::network(self.key, None)),
        }
    }

    /// Logits of a batch without recording a graph; dropout active only if `stochastic`.
    pub fn logits(&self, states: &[f32], n: usize, stochastic: bool) -> Vec<f32> {
        check_batch(states, n, self.input_dim());
        let x = match &self.torso {
            None => self.matrix(states.to_vec(), n),
            Some(torso) => self.matrix(torso.forward(states, n), n),
        };
        super::values(&self.forward_dense(x, stochastic, false))
    }

    /// `n` rows of the dense part's input width.
    fn matrix(&self, values: Vec<f32>, n: usize) -> Matrix {
        self.dev.tensor_from_vec(values, (n, self.sizes[0]))
    }

    fn forward_dense<T>(
        &self,
        x: Tensor<(usize, usize), f32, Device, T>,
        dropout: bool,
        input_gradient: bool,
    ) -> Tensor<(usize, usize), f32, Device, T>
    where
        T: Tape<f32, Device>,
    {
        let p = self.arch.dropout;
        let dropout = (dropout && p > 0.0).then_some(p);
        dense_forward(x, &self.layers, false, dropout, input_gradient)
    }

    /// A plain-Rust copy of a dense-only network for fast greedy inference (no dropout).
    ///
    /// # Panics
    /// If the network has a convolutional torso (use [`Network::greedy_policy`]).
    pub fn to_inference(&self) -> super::InferenceMlp {
        assert!(
            self.torso.is_none(),
            "InferenceMlp is for dense networks; use greedy_policy"
        );
        super::InferenceMlp::new(
            self.layers
                .iter()
                .map(|l| (l.w.to_vec(), l.b.to_vec()))
                .collect(),
            self.sizes.clone(),
        )
    }

    /// The greedy policy `argmax` of the logits: a plain-Rust [`super::InferenceMlp`] for a
    /// dense network, the network itself (one-observation batches) with a torso.
    pub fn greedy_policy(&self) -> Box<dyn Policy> {
        if self.torso.is_none() {
            Box::new(self.to_inference())
        } else {
            Box::new(self.clone())
        }
    }

    /// Every parameter as `(name, shape, values)`, in a fixed order (`conv{i}.weight`,
    /// `conv{i}.bias` for the torso, then `layer{i}.weight`, `layer{i}.bias`); used by
    /// checkpoints.
    pub fn named_parameters(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let mut out = Vec::new();
        if let Some(torso) = &self.torso {
            torso_parameters(torso, &mut out);
        }
        dense_parameters(&self.layers, "layer", &mut out);
        out
    }

    /// Replace every parameter from values in [`Network::named_parameters`] order and shapes
    /// (e.g. weights set by hand in a test, or loaded from elsewhere).
    ///
    /// # Panics
    /// If there are fewer tensors than parameters or a tensor has the wrong length.
    pub fn set_parameters(&mut self, values: Vec<Vec<f32>>) {
        let mut it = values.into_iter();
        if let Some(torso) = &mut self.torso {
            for c in &mut Arc::make_mut(torso).layers {
                c.w = it.next().expect("filters");
                c.b = it.next().expect("bias");
            }
        }
        for l in &mut self.layers {
            l.set(it.next().expect("weight"), it.next().expect("bias"));
        }
    }
}

impl Policy for Network {
    fn act(&mut self, observation: &[f32]) -> u32 {
        super::argmax(&self.logits(observation, 1, false)) as u32
    }

    fn action_probs(&mut self, observation: &[f32]) -> Option<Vec<f32>> {
        Some(super::softmax_rows(
            &self.logits(observation, 1, false),
            self.output_dim(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testutil::small_cnn;

    #[test]
    fn inference_copy_matches_the_tensor_forward() {
        let mlp = Network::new(&[3, 5, 4, 2], 0.0, 1);
        let states = [0.1, -0.5, 2.0, 1.0, 0.0, -1.0];
        let logits = mlp.logits(&states, 2, false);
        let inf = mlp.to_inference();
        for r in 0..2 {
            let got = inf.logits(&states[r * 3..r * 3 + 3]);
            for c in 0..2 {
                assert!((got[c] - logits[r * 2 + c]).abs() < 1e-5);
            }
        }
    }

    /// The whole chain (torso by hand, dense head as one recorded op, CE loss) against central
    /// finite differences of the loss in a filter weight of each torso layer and a dense weight.
    #[test]
    fn cnn_gradient_through_the_torso_matches_finite_differences() {
        use crate::nn::{LossGraph, PositiveKind};
        let net = Network::build(&small_cnn(), 4).unwrap();
        assert_eq!(net.sizes(), &[3 * 2 * 2, 6, 3]);
        let n = 3;
        let x: Vec<f32> = (0..n * 128).map(|i| ((i as f32) * 0.77).sin()).collect();
        let labels = [0, 2, 1];
        let loss = |m: &Network| {
            LossGraph::new(m.forward_taped(&x, n, false), &labels, PositiveKind::Ce)
                .finish(None)
                .value()
        };
        let grads = LossGraph::new(net.forward_taped(&x, n, false), &labels, PositiveKind::Ce)
            .finish(None)
            .backward();
        let params = net.named_parameters();
        let analytic: Vec<Vec<f32>> = grads
            .torso(net.key)
            .unwrap()
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .chain(net.layers.iter().flat_map(|l| {
                let (w, b) = l.gradients(&grads);
                [w.to_vec(), b.to_vec()]
            }))
            .collect();
        assert_eq!(analytic.len(), params.len());
        let h = 1e-3f32;
        for (p, (name, _, values)) in params.iter().enumerate() {
            for j in (0..values.len()).step_by(values.len().div_ceil(5)) {
                let at = |delta: f32| {
                    let mut all: Vec<Vec<f32>> = params.iter().map(|(_, _, v)| v.clone()).collect();
                    all[p][j] += delta;
                    let mut m = net.clone();
                    m.set_parameters(all);
                    loss(&m)
                };
                let numeric = (at(h) - at(-h)) / (2.0 * f64::from(h));
                let got = f64::from(analytic[p][j]);
                assert!(
                    (numeric - got).abs() < 2e-3,
                    "{name}[{j}]: finite difference {numeric}, gradient {got}"
                );
            }
        }
    }

    /// [`crate::nn::Grads::network`] reads what the optimiser reads, torso and dense layers.
    #[test]
    fn a_networks_gradients_are_readable_in_parameter_order() {
        use crate::nn::testutil::gradients_of;
        use crate::nn::{LossGraph, PositiveKind};
        let net = Network::build(&small_cnn(), 2).unwrap();
        let x: Vec<f32> = (0..2 * 128).map(|i| ((i as f32) * 0.31).cos()).collect();
        let grads = LossGraph::new(net.forward_taped(&x, 2, false), &[1, 2], PositiveKind::Ce)
            .finish(None)
            .backward();
        let got = grads.network(&net);
        assert_eq!(got, gradients_of(&net, &grads));
        let lens: Vec<usize> = net
            .named_parameters()
            .iter()
            .map(|(_, _, v)| v.len())
            .collect();
        assert_eq!(got.iter().map(Vec::len).collect::<Vec<_>>(), lens);
        assert!(got.iter().all(|g| g.iter().any(|&v| v != 0.0)));
    }

    /// A torso network learns which of two channels holds a bright pixel (Adam on the torso
    /// and the head), and its greedy policy agrees with its logits.
    #[test]
    fn cnn_learns_a_visual_rule() {
        use crate::nn::{Adam, AdamConfig, LossGraph, PositiveKind};
        let mut arch = small_cnn();
        arch.outputs = 2;
        let mut net = Network::build(&arch, 1).unwrap();
        let mut adam = Adam::new(
            &net,
            AdamConfig {
                lr: 3e-3,
                ..AdamConfig::default()
            },
        );
        let mut rng = crate::rng::derived_rng(5, &["images"]);
        let batch = |rng: &mut crate::rng::Rng| {
            let mut x = vec![0.0f32; 16 * 128];
            let mut y = vec![0u32; 16];
            for i in 0..16 {
                // Rows and columns 0..7: the stride-2 3×3 filters never see the eighth.
                let (c, r, col) = (
                    rng.gen_range(0..2),
                    rng.gen_range(0..7),
                    rng.gen_range(0..7),
                );
                x[i * 128 + c * 64 + r * 8 + col] = 1.0;
                y[i] = c as u32;
            }
            (x, y)
        };
        for _ in 0..1000 {
            let (x, y) = batch(&mut rng);
            let loss =
                LossGraph::new(net.forward_taped(&x, 16, false), &y, PositiveKind::Ce).finish(None);
            adam.step(&mut net, &loss.backward());
        }
        let (x, y) = batch(&mut rng);
        let mut policy = net.greedy_policy();
        let correct = (0..16)
            .filter(|&i| policy.act(&x[i * 128..(i + 1) * 128]) == y[i])
            .count();
        assert_eq!(correct, 16, "{correct}/16 correct");
    }

    #[test]
    fn same_seed_same_weights_and_dropout_only_when_asked() {
        let a = Network::new(&[2, 8, 3], 0.5, 7);
        let b = Network::new(&[2, 8, 3], 0.5, 7);
        assert_eq!(a.named_parameters(), b.named_parameters());
        let x = [0.3, -0.2];
        assert_eq!(a.logits(&x, 1, false), a.logits(&x, 1, false));
        let draws: Vec<Vec<f32>> = (0..8).map(|_| a.logits(&x, 1, true)).collect();
        assert!(
            draws.iter().any(|d| d != &draws[0]),
            "dropout never changed the output"
        );
    }
}
