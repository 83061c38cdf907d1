//! A multi-layer perceptron with run-time sizes on dfdx tensors: `Linear → ReLU (→ dropout)`
//! per hidden layer, then a linear output layer of logits.

use super::{Device, Matrix, Vector};
use crate::model::TargetModel;
use dfdx::shapes::{Axis, HasShape};
use dfdx::tensor::{Tape, Tensor, TensorFromVec, Trace};
use dfdx::tensor_ops::{BroadcastTo, TryMatMul};
use rand::Rng;

/// The hidden layers' non-linearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// `max(0, x)`.
    Relu,
}

/// One fully connected layer: `y = x·W + b`, `W: in × out`.
#[derive(Clone, Debug)]
pub(crate) struct Dense {
    pub(crate) w: Matrix,
    pub(crate) b: Vector,
}

/// A multi-layer perceptron classifier producing logits.
#[derive(Clone, Debug)]
pub struct Mlp {
    dev: Device,
    pub(crate) layers: Vec<Dense>,
    sizes: Vec<usize>,
    dropout: f32,
}

impl Mlp {
    /// An MLP with layer sizes `sizes = [input, hidden…, output]`, dropout probability
    /// `dropout` after each hidden activation (0 = none), initialised like PyTorch's `Linear`
    /// (weights and biases uniform in `±1/√fan_in`) from `seed`. The dropout masks come from a
    /// device generator also derived from `seed`.
    pub fn new(sizes: &[usize], dropout: f32, seed: u64) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|&s| s > 0),
            "bad MLP sizes {sizes:?}"
        );
        assert!(
            (0.0..1.0).contains(&dropout),
            "dropout {dropout} not in [0, 1)"
        );
        let dev = Device::seed_from_u64(crate::rng::derive_seed(seed, &["mlp", "dropout"]));
        let mut rng = crate::rng::derived_rng(seed, &["mlp", "init"]);
        let layers = sizes
            .windows(2)
            .map(|io| {
                let (fan_in, fan_out) = (io[0], io[1]);
                let bound = 1.0 / (fan_in as f32).sqrt();
                let mut draw = |n| {
                    (0..n)
                        .map(|_| rng.gen_range(-bound..bound))
                        .collect::<Vec<f32>>()
                };
                Dense {
                    w: dev.tensor_from_vec(draw(fan_in * fan_out), (fan_in, fan_out)),
                    b: dev.tensor_from_vec(draw(fan_out), (fan_out,)),
                }
            })
            .collect();
        Self {
            dev,
            layers,
            sizes: sizes.to_vec(),
            dropout,
        }
    }

    /// `[input, hidden…, output]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The dropout probability after each hidden layer.
    pub fn dropout(&self) -> f32 {
        self.dropout
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width (number of logits).
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("sizes has ≥ 2 entries")
    }

    /// Forward a batch (row-major `n × input`) recording the graph for back-propagation.
    /// Dropout is applied when `train_dropout` is true (and the model has dropout).
    pub fn forward_taped(&self, states: &[f32], n: usize, train_dropout: bool) -> super::Logits {
        let x = self.input(states, n).leaky_traced();
        super::Logits::new(self.forward_tensor(x, train_dropout))
    }

    /// Logits of a batch without recording a graph; dropout active only if `stochastic`.
    pub fn logits(&self, states: &[f32], n: usize, stochastic: bool) -> Vec<f32> {
        self.forward_tensor(self.input(states, n), stochastic)
            .as_vec()
    }

    fn input(&self, states: &[f32], n: usize) -> Matrix {
        assert_eq!(
            states.len(),
            n * self.input_dim(),
            "batch of {n} needs {} values",
            n * self.input_dim()
        );
        self.dev
            .tensor_from_vec(states.to_vec(), (n, self.input_dim()))
    }

    fn forward_tensor<T>(
        &self,
        mut x: Tensor<(usize, usize), f32, Device, T>,
        dropout: bool,
    ) -> Tensor<(usize, usize), f32, Device, T>
    where
        T: Tape<f32, Device> + dfdx::tensor::Merge<dfdx::tensor::NoneTape>,
    {
        let n = x.shape().0;
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let out = layer.b.shape().0;
            x = x.matmul(layer.w.clone()) + layer.b.clone().broadcast_like::<_, Axis<0>>(&(n, out));
            if i < last {
                x = x.relu();
                if dropout && self.dropout > 0.0 {
                    x = x.dropout(self.dropout);
                }
            }
        }
        x
    }

    /// A plain-Rust copy for fast greedy inference (no dropout).
    pub fn to_inference(&self) -> super::InferenceMlp {
        super::InferenceMlp::new(
            self.layers
                .iter()
                .map(|l| (l.w.as_vec(), l.b.as_vec()))
                .collect(),
            self.sizes.clone(),
        )
    }

    /// Every parameter as `(name, shape, values)`, in a fixed order (`layer{i}.weight`,
    /// `layer{i}.bias`); used by checkpoints.
    pub fn named_parameters(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let mut out = Vec::new();
        for (i, l) in self.layers.iter().enumerate() {
            let (fi, fo) = *l.w.shape();
            out.push((format!("layer{i}.weight"), vec![fi, fo], l.w.as_vec()));
            out.push((format!("layer{i}.bias"), vec![fo], l.b.as_vec()));
        }
        out
    }

    /// Replace every parameter from values in [`Mlp::named_parameters`] order and shapes.
    pub(crate) fn set_parameters(&mut self, values: Vec<Vec<f32>>) {
        let mut it = values.into_iter();
        for l in &mut self.layers {
            let (fi, fo) = *l.w.shape();
            l.w = self
                .dev
                .tensor_from_vec(it.next().expect("weight"), (fi, fo));
            l.b = self.dev.tensor_from_vec(it.next().expect("bias"), (fo,));
        }
    }
}

impl TargetModel for Mlp {
    fn num_actions(&self) -> usize {
        self.output_dim()
    }

    fn has_dropout(&self) -> bool {
        self.dropout > 0.0
    }

    fn batch_logits(&self, states: &[f32], n: usize) -> Vec<f32> {
        self.logits(states, n, false)
    }

    fn stochastic_probs(&self, states: &[f32], n: usize) -> Vec<f32> {
        super::softmax_rows(&self.logits(states, n, true), self.output_dim())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_sample_loss_matches_the_training_loss() {
        use crate::nn::{LossGraph, PositiveKind};
        let mlp = Mlp::new(&[3, 6, 4], 0.0, 2);
        let states: Vec<f32> = (0..15).map(|i| (i as f32 * 0.7).cos()).collect();
        let labels = [0, 3, 1, 2, 2];
        for kind in [PositiveKind::Ce, PositiveKind::Gce { q: 0.7 }] {
            let graph = LossGraph::new(mlp.forward_taped(&states, 5, false), &labels, kind);
            let reference = mlp.per_sample_loss(&states, &labels, kind);
            for (a, b) in graph.per_sample_positive().iter().zip(&reference) {
                assert!((f64::from(*a) - b).abs() < 1e-5, "{kind:?}: {a} vs {b}");
            }
        }
        let p = mlp.probs(&states, 5);
        assert!(p
            .chunks(4)
            .all(|r| (r.iter().sum::<f32>() - 1.0).abs() < 1e-5));
    }

    #[test]
    fn inference_copy_matches_the_tensor_forward() {
        let mlp = Mlp::new(&[3, 5, 4, 2], 0.0, 1);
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

    #[test]
    fn same_seed_same_weights_and_dropout_only_when_asked() {
        let a = Mlp::new(&[2, 8, 3], 0.5, 7);
        let b = Mlp::new(&[2, 8, 3], 0.5, 7);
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
