//! The tensor side of the losses. The action losses (method §4–§5): the positive term (CE or
//! GCE) per sample and the soft negative term, combined as `(Σ L_pos + λ_neg·Σ L_neg) / B`.
//! *Which* samples get a negative term and with which targets is decided outside, in
//! [`crate::loss`]; this module only does the differentiable arithmetic. Besides: the DQN's
//! TD loss ([`td_huber_loss`]), a weighted squared error ([`mse_loss`]) and the penalty
//! `mean(z²)` ([`square_penalty`]). Every loss takes a [`Logits`] (any network's or head's
//! outputs), and losses add and scale into one [`Loss`].

use super::conv::{Torso, TorsoTape};
use super::{Matrix, Tape, TapedMatrix};
use dfdx::shapes::{HasShape, Rank0};
use dfdx::tensor::{
    Cpu, Gradients, Merge, PutTape, SplitTape, Tensor, TensorFromVec, Trace, WithEmptyTape,
};
use dfdx::tensor_ops::{Backward, SumTo};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;

/// The positive (per-sample) loss on the noisy label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositiveKind {
    /// Softmax cross-entropy `−ln p_a`.
    Ce,
    /// Generalised cross-entropy `(1 − p_a^q)/q` (Zhang & Sabuncu 2018).
    Gce {
        /// The exponent `q ∈ (0, 1]`.
        q: f32,
    },
}

/// A batch of network outputs (logits, Q-values or regression values, one row per sample)
/// that remembers how it was computed, for back-propagation: what [`super::Network`]'s and
/// [`super::MultiHead`]'s taped forward passes return, and what every loss takes.
pub struct Logits {
    pub(crate) t: TapedMatrix,
    pub(crate) pending: Pending,
}

/// The part of a recorded forward pass that dfdx does not trace: a network's convolutional
/// torso, its tape, and the leaf tensor through which its features entered the graph.
pub(crate) struct TorsoGraph {
    pub(crate) torso: Arc<Torso>,
    pub(crate) tape: TorsoTape,
    pub(crate) features: Matrix,
    /// The parameter set owning the torso (see [`super::new_parameter_key`]).
    pub(crate) key: u64,
}

impl TorsoGraph {
    /// The torso's gradients from those of the dense graph.
    fn backward(self, dense: &Gradients<f32, Cpu>) -> Vec<(Vec<f32>, Vec<f32>)> {
        let d_features = super::values(&dense.get(&self.features));
        self.torso.backward(&self.tape, &d_features)
    }
}

/// What an output or a loss carries besides the dfdx tape of its own tensor, for
/// [`Loss::backward`]: the torso graphs it alone owns, the forward passes it shares with other
/// outputs, and the parameter sets that took part.
#[derive(Default)]
pub(crate) struct Pending {
    torsos: Vec<TorsoGraph>,
    shared: Vec<Rc<SharedPass>>,
    sets: Vec<u64>,
}

impl Pending {
    /// A network's own forward pass: parameter set `key`, and its torso graph if any.
    pub(crate) fn network(key: u64, torso: Option<TorsoGraph>) -> Self {
        Self {
            torsos: torso.into_iter().collect(),
            shared: Vec::new(),
            sets: vec![key],
        }
    }

    /// A handle on the shared pass `pass`.
    pub(crate) fn shared(pass: &Rc<SharedPass>) -> Self {
        Self {
            shared: vec![pass.clone()],
            ..Self::default()
        }
    }

    /// Both, a shared pass appearing once.
    pub(crate) fn merge(mut self, other: Self) -> Self {
        self.torsos.extend(other.torsos);
        for p in other.shared {
            if !self.shared.iter().any(|q| Rc::ptr_eq(q, &p)) {
                self.shared.push(p);
            }
        }
        for k in other.sets {
            if !self.sets.contains(&k) {
                self.sets.push(k);
            }
        }
        self
    }
}

/// A recorded computation that several outputs depend on (the trunk of a
/// [`super::MultiHead`], an output split by [`Logits::fork`]): its dfdx tape and what it in
/// turn depends on, kept until the first [`Loss::backward`] that needs it merges them in.
/// A pass runs backward once, so the losses on all outputs that share it must be added
/// before back-propagating.
pub(crate) struct SharedPass(RefCell<Option<(Tape, Pending)>>);

impl SharedPass {
    pub(crate) fn new(tape: Tape, pending: Pending) -> Rc<Self> {
        Rc::new(Self(RefCell::new(Some((tape, pending)))))
    }
}

impl Logits {
    /// Outputs computed without a network (tests).
    #[cfg(test)]
    pub(crate) fn new(t: TapedMatrix) -> Self {
        Self {
            t,
            pending: Pending::default(),
        }
    }

    /// `(rows, cols)` = (batch size, outputs per sample).
    pub fn shape(&self) -> (usize, usize) {
        *self.t.shape()
    }

    /// The values, row-major.
    pub fn values(&self) -> Vec<f32> {
        super::values(&self.t)
    }

    /// Two handles on these outputs, for two losses on them (e.g. a head's CE and
    /// [`super::square_penalty`] of the same logits): add the two losses and call
    /// [`Loss::backward`] once, and the gradients of both flow back through one copy of the
    /// graph that computed the outputs. (Back-propagating one loss alone is also correct;
    /// the other can then no longer be back-propagated.)
    pub fn fork(self) -> (Logits, Logits) {
        let (t, tape) = self.t.split_tape();
        let pass = SharedPass::new(tape, self.pending);
        let handle = || Logits {
            t: t.clone().leaky_traced(),
            pending: Pending::shared(&pass),
        };
        (handle(), handle())
    }
}

/// A scalar loss that can be back-propagated. Losses add (`a + b`) and scale (`w * a`, `a * w`)
/// into one loss whose [`Loss::backward`] gives the gradient of the weighted sum, whatever
/// networks, heads and forward passes its parts came from.
pub struct Loss {
    /// A tensor whose gradient is the loss's gradient (its value may differ, see
    /// [`LossGraph::finish`]).
    graph: Tensor<Rank0, f32, Cpu, Tape>,
    value: f64,
    negative_sum: f64,
    pending: Pending,
}

impl Loss {
    /// A loss whose gradient is that of `graph` and whose value is `value`.
    pub(crate) fn from_graph(
        graph: Tensor<Rank0, f32, Cpu, Tape>,
        value: f64,
        pending: Pending,
    ) -> Self {
        Self {
            graph,
            value,
            negative_sum: 0.0,
            pending,
        }
    }

    /// The loss value.
    pub fn value(&self) -> f64 {
        self.value
    }

    /// `Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)`: the unweighted sum of the negative term over
    /// the batch (0 without one). A diagnostic, not a part of the loss: for a sum it is the
    /// sum of the parts', and scaling leaves it unchanged.
    pub fn negative_sum(&self) -> f64 {
        self.negative_sum
    }

    /// Back-propagate: the gradient of the loss with respect to every parameter used (the
    /// dense layers' by dfdx's tape, through their recorded operations, then a torso's by hand
    /// from its features' gradient).
    ///
    /// # Panics
    /// If a forward pass this loss depends on (a [`super::MultiHead`]'s trunk, a forked
    /// output) was already back-propagated by another loss: add the losses first.
    pub fn backward(self) -> Grads {
        let Loss {
            mut graph, pending, ..
        } = self;
        let Pending {
            mut torsos,
            shared: mut work,
            mut sets,
        } = pending;
        let mut merged: Vec<Rc<SharedPass>> = Vec::new();
        while let Some(pass) = work.pop() {
            if merged.iter().any(|p| Rc::ptr_eq(p, &pass)) {
                continue;
            }
            let (tape, inner) = pass.0.borrow_mut().take().expect(
                "a forward pass this loss depends on was already back-propagated by another \
                 loss: add the losses on outputs of one pass, then call backward once",
            );
            let (g, own) = graph.split_tape();
            graph = g.put_tape(own.merge(tape));
            torsos.extend(inner.torsos);
            work.extend(inner.shared);
            for k in inner.sets {
                if !sets.contains(&k) {
                    sets.push(k);
                }
            }
            merged.push(pass);
        }
        super::flush::region(|| Self::run_backward(graph, torsos, sets))
    }

    /// The back-propagation of [`Loss::backward`] once every shared pass is merged in.
    fn run_backward(
        graph: Tensor<Rank0, f32, Cpu, Tape>,
        torsos: Vec<TorsoGraph>,
        sets: Vec<u64>,
    ) -> Grads {
        let (dense, params) = super::dense::ParamGrads::collect(|| graph.backward());
        let mut torso: Vec<(u64, TorsoGrads)> = Vec::new();
        for t in torsos {
            let key = t.key;
            let layers = t.backward(&dense);
            match torso.iter_mut().find(|(k, _)| *k == key) {
                None => torso.push((key, layers)),
                Some((_, sum)) => {
                    for ((sw, sb), (w, b)) in sum.iter_mut().zip(layers) {
                        sw.iter_mut().zip(w).for_each(|(s, v)| *s += v);
                        sb.iter_mut().zip(b).for_each(|(s, v)| *s += v);
                    }
                }
            }
        }
        Grads {
            dense,
            params,
            torso,
            sets,
        }
    }
}

impl std::ops::Add for Loss {
    type Output = Loss;

    /// The sum: values add, gradients add.
    fn add(self, rhs: Loss) -> Loss {
        Loss {
            graph: self.graph + rhs.graph,
            value: self.value + rhs.value,
            negative_sum: self.negative_sum + rhs.negative_sum,
            pending: self.pending.merge(rhs.pending),
        }
    }
}

impl std::ops::Mul<f32> for Loss {
    type Output = Loss;

    /// The loss times `w` (value and gradient).
    fn mul(self, w: f32) -> Loss {
        Loss {
            graph: self.graph * w,
            value: self.value * f64::from(w),
            negative_sum: self.negative_sum,
            pending: self.pending,
        }
    }
}

impl std::ops::Mul<Loss> for f32 {
    type Output = Loss;

    /// `w` times the loss (value and gradient).
    fn mul(self, loss: Loss) -> Loss {
        loss * self
    }
}

/// Per torso layer, `(∂L/∂W, ∂L/∂b)`.
type TorsoGrads = Vec<(Vec<f32>, Vec<f32>)>;

/// Gradients from [`Loss::backward`], read by optimisers.
pub struct Grads {
    /// dfdx's gradients of the graph's other tensors (leaves: the tests read them).
    #[cfg_attr(not(test), allow(dead_code))]
    pub(crate) dense: Gradients<f32, Cpu>,
    /// The dense layers' parameter gradients.
    pub(crate) params: super::dense::ParamGrads,
    /// Per parameter set with a torso (its key): per torso layer, `(∂L/∂W, ∂L/∂b)`.
    torso: Vec<(u64, TorsoGrads)>,
    /// The parameter sets that took part in the loss.
    sets: Vec<u64>,
}

impl Grads {
    /// The gradient of every parameter tensor of `net`, in [`super::Network::named_parameters`]
    /// order (zeros for a network that took part without reaching the loss), e.g. for a
    /// finite-difference check of a loss composed outside `nn`.
    ///
    /// # Panics
    /// If `net` took no part in the loss.
    pub fn network(&self, net: &super::Network) -> Vec<Vec<f32>> {
        use super::adam::sealed::ParameterSet;
        assert!(
            self.has_set(net.key),
            "gradients of another network: it took no part in the loss"
        );
        let mut out = Vec::new();
        net.clone()
            .update_parameters(self, &mut |_, g| out.push(g.to_vec()));
        out
    }

    /// Whether parameter set `key` took part in the loss.
    pub(crate) fn has_set(&self, key: u64) -> bool {
        self.sets.contains(&key)
    }

    /// The torso gradients of parameter set `key` (per layer `(∂L/∂W, ∂L/∂b)`), if it has a
    /// torso that took part.
    pub(crate) fn torso(&self, key: u64) -> Option<&[(Vec<f32>, Vec<f32>)]> {
        self.torso
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, g)| g.as_slice())
    }
}

/// One batch's loss under construction: the positive term is built first (its per-sample
/// values and the batch's probabilities are then readable), the negative term last.
pub struct LossGraph {
    for_negative: TapedMatrix,
    pending: Pending,
    positive_sum: Tensor<Rank0, f32, Cpu, Tape>,
    per_sample: Vec<f32>,
    probs: Vec<f32>,
    rows: usize,
    cols: usize,
}

impl LossGraph {
    /// Build the positive term of `logits` against `labels`.
    pub fn new(logits: Logits, labels: &[u32], kind: PositiveKind) -> Self {
        let (rows, cols) = logits.shape();
        assert_eq!(
            labels.len(),
            rows,
            "{} labels for a batch of {rows}",
            labels.len()
        );
        // The logits are used twice: the negative term's use gets a copy with an empty tape,
        // and the two tapes merge when the terms are added.
        let Logits { t: logits, pending } = logits;
        let for_negative = logits.with_empty_tape();
        let super::positive::Positive {
            sum: positive_sum,
            per_sample,
            probs,
        } = super::positive::positive_sum(logits, labels, kind);
        Self {
            for_negative,
            pending,
            positive_sum,
            per_sample,
            probs,
            rows,
            cols,
        }
    }

    fn positive_value(&self) -> f64 {
        self.per_sample.iter().map(|&x| f64::from(x)).sum()
    }

    /// `L_pos,i` for every sample of the batch.
    pub fn per_sample_positive(&self) -> &[f32] {
        &self.per_sample
    }

    /// The batch's softmax probabilities, row-major (no gradient).
    pub fn probs(&self) -> &[f32] {
        &self.probs
    }

    /// Batch size.
    pub fn batch_size(&self) -> usize {
        self.rows
    }

    /// Number of actions.
    pub fn num_actions(&self) -> usize {
        self.cols
    }

    /// The loss `(Σ_i L_pos,i + λ·Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)) / B`, where
    /// `negative = Some((y, λ))` gives the row-major soft targets `y` (a zero row for a
    /// sample without a negative term); `None` gives the positive term alone.
    ///
    /// The negative term enters the graph through its exact gradient with respect to the
    /// logits, `G_ij = y_ij·p_ij/(1−p_ij) − p_ij·Σ_k y_ik·p_ik/(1−p_ik)` (terms with
    /// `1 − p_ik < 1e-7` have zero gradient, as the `max` does), as the surrogate `Σ G ⊙ z`:
    /// two tensor ops instead of eight, the same gradient. Its value is computed alongside.
    pub fn finish(self, negative: Option<(&[f32], f32)>) -> Loss {
        let scale = 1.0 / self.rows as f32;
        let positive = self.positive_value();
        let Some((targets, lambda)) = negative else {
            return Loss {
                graph: self.positive_sum * scale,
                value: positive * f64::from(scale),
                negative_sum: 0.0,
                pending: self.pending,
            };
        };
        assert_eq!(targets.len(), self.rows * self.cols);
        let (negative, grad) = negative_term(&self.probs, targets, self.cols, lambda * scale);
        let dev = self.for_negative.device().clone();
        let g = dev.tensor_from_vec(grad, (self.rows, self.cols));
        let surrogate = (self.for_negative * g).sum::<Rank0, _>();
        Loss {
            graph: self.positive_sum * scale + surrogate,
            value: (positive + f64::from(lambda) * negative) * f64::from(scale),
            negative_sum: negative,
            pending: self.pending,
        }
    }
}

/// The DQN temporal-difference loss (Mnih et al. 2015): the mean over the batch of the Huber
/// loss (δ = 1, i.e. PyTorch's `smooth_l1_loss`) of `Q(s_i, a_i) − y_i`, where `q` holds the
/// Q-values of every action (row `i` = state `i`), `actions` the taken actions and `targets`
/// the TD targets `y_i` (computed outside, without gradient).
///
/// Like [`LossGraph::finish`]'s negative term it enters the graph through its exact gradient
/// with respect to `q`, `G_ij = [j = a_i]·clamp(Q(s_i, a_i) − y_i, −1, 1)/B`, as the surrogate
/// `Σ G ⊙ q`; the value is computed alongside.
pub fn td_huber_loss(q: Logits, actions: &[u32], targets: &[f32]) -> Loss {
    huber(q, actions, targets, None)
}

/// [`td_huber_loss`] with one weight per sample (no gradient): `(1/B)·Σ_i w_i·huber(Q(s_i,
/// a_i) − y_i)`, gradient `G_ij = [j = a_i]·w_i·clamp(Q(s_i, a_i) − y_i, −1, 1)/B`. UWAC's
/// uncertainty-weighted Bellman error (Wu et al. 2021, method §6) weights each transition by
/// `β / Var[Q_target]`.
///
/// # Panics
/// As [`td_huber_loss`], and if `weights` does not have one entry per sample.
pub fn td_huber_loss_weighted(
    q: Logits,
    actions: &[u32],
    targets: &[f32],
    weights: &[f32],
) -> Loss {
    huber(q, actions, targets, Some(weights))
}

fn huber(q: Logits, actions: &[u32], targets: &[f32], weights: Option<&[f32]>) -> Loss {
    let (rows, cols) = q.shape();
    assert_eq!(
        actions.len(),
        rows,
        "{} actions for a batch of {rows}",
        actions.len()
    );
    assert_eq!(
        targets.len(),
        rows,
        "{} targets for a batch of {rows}",
        targets.len()
    );
    if let Some(w) = weights {
        assert_eq!(w.len(), rows, "{} weights for a batch of {rows}", w.len());
    }
    let values = q.values();
    let scale = 1.0 / rows as f64;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; rows * cols];
    for (i, (&a, &y)) in actions.iter().zip(targets).enumerate() {
        let a = a as usize;
        assert!(a < cols, "action {a} out of range for {cols} Q-values");
        let d = f64::from(values[i * cols + a]) - f64::from(y);
        let h = if d.abs() <= 1.0 {
            0.5 * d * d
        } else {
            d.abs() - 0.5
        };
        match weights {
            // The unweighted arithmetic exactly as before weights existed (pinned DQN bits).
            None => {
                value += h;
                grad[i * cols + a] = (d.clamp(-1.0, 1.0) * scale) as f32;
            }
            Some(w) => {
                let w = f64::from(w[i]);
                value += w * h;
                grad[i * cols + a] = (w * d.clamp(-1.0, 1.0) * scale) as f32;
            }
        }
    }
    let Logits { t: q, pending } = q;
    let dev = q.device().clone();
    let g = dev.tensor_from_vec(grad, (rows, cols));
    Loss::from_graph((q * g).sum::<Rank0, _>(), value * scale, pending)
}

/// Weights of [`mse_loss`]: per output column (e.g. CIL's `λ_a` on the action columns) and
/// per sample (e.g. 0/1 masks selecting the samples whose command chose this head). `None`:
/// all ones.
#[derive(Debug, Clone, Copy, Default)]
pub struct MseWeights<'a> {
    /// One weight per output column, `c_j`.
    pub columns: Option<&'a [f32]>,
    /// One weight per sample (row), `r_i`.
    pub rows: Option<&'a [f32]>,
}

/// The (weighted) squared error `(1/B)·Σ_i r_i·Σ_j c_j·(y_ij − t_ij)²` of the outputs `y`
/// (`B × K`, e.g. a head's) against the row-major targets `t` (no gradient): the mean over
/// the batch of the squared Euclidean distance, **not** divided by `K` (PyTorch's
/// `mse_loss(y, t, reduction="none").sum(1).mean()`). With `c = (1, λ, λ)` it is CIL's
/// `‖s − s_gt‖² + λ‖a − a_gt‖²` averaged over the batch; with 0/1 row weights `r` the loss of
/// the samples routed to one head, still divided by the whole batch `B`, so that the heads'
/// losses add up to the batch mean.
///
/// It enters the graph through its exact gradient `G_ij = 2·r_i·c_j·(y_ij − t_ij)/B` as the
/// surrogate `Σ G ⊙ y` (as [`td_huber_loss`]); the value is computed alongside in `f64`.
pub fn mse_loss(outputs: Logits, targets: &[f32], weights: MseWeights<'_>) -> Loss {
    let (rows, cols) = outputs.shape();
    assert_eq!(
        targets.len(),
        rows * cols,
        "{} targets for {rows} × {cols} outputs",
        targets.len()
    );
    if let Some(c) = weights.columns {
        assert_eq!(
            c.len(),
            cols,
            "{} column weights for {cols} outputs",
            c.len()
        );
    }
    if let Some(r) = weights.rows {
        assert_eq!(
            r.len(),
            rows,
            "{} row weights for a batch of {rows}",
            r.len()
        );
    }
    let values = outputs.values();
    let scale = 1.0 / rows as f64;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; rows * cols];
    for (i, ((y, t), g)) in values
        .chunks(cols)
        .zip(targets.chunks(cols))
        .zip(grad.chunks_mut(cols))
        .enumerate()
    {
        let r = weights.rows.map_or(1.0, |r| f64::from(r[i]));
        for j in 0..cols {
            let w = r * weights.columns.map_or(1.0, |c| f64::from(c[j]));
            let d = f64::from(y[j]) - f64::from(t[j]);
            value += w * d * d;
            g[j] = (2.0 * w * d * scale) as f32;
        }
    }
    surrogate_loss(outputs, grad, value * scale)
}

/// The penalty `mean(z²) = (1/(B·K))·Σ_ij z_ij²` of outputs `z` (`B × K`, e.g. BCQ's
/// imitation logits, whose loss adds `1e-2·mean(z²)`): the mean over **every entry**, as
/// PyTorch's `z.pow(2).mean()`. Gradient `2·z_ij/(B·K)`, entered as the surrogate `Σ G ⊙ z`.
pub fn square_penalty(outputs: Logits) -> Loss {
    let (rows, cols) = outputs.shape();
    let values = outputs.values();
    let scale = 1.0 / (rows * cols) as f64;
    let value = values.iter().map(|&z| f64::from(z).powi(2)).sum::<f64>() * scale;
    let grad = values
        .iter()
        .map(|&z| (2.0 * f64::from(z) * scale) as f32)
        .collect();
    surrogate_loss(outputs, grad, value)
}

/// A loss of value `value` whose gradient with respect to `outputs` is `grad` (row-major,
/// computed outside, e.g. in closed form): the graph `Σ grad ⊙ outputs`, how
/// [`td_huber_loss`], [`mse_loss`] and [`square_penalty`] enter the graph, and how a loss
/// module outside `nn` adds a term of its own (USN's removal of selected samples from the
/// positive term).
///
/// # Panics
/// If `grad` does not have one value per output.
pub fn surrogate_loss(outputs: Logits, grad: Vec<f32>, value: f64) -> Loss {
    let shape = outputs.shape();
    assert_eq!(
        grad.len(),
        shape.0 * shape.1,
        "a gradient of {} values for {shape:?} outputs",
        grad.len()
    );
    let Logits { t, pending } = outputs;
    let g = t.device().clone().tensor_from_vec(grad, shape);
    Loss::from_graph((t * g).sum::<Rank0, _>(), value, pending)
}

/// `Σ_i Σ_k −y_ik ln max(1 − p_ik, 1e-7)` and its gradient with respect to the logits,
/// multiplied by `weight`.
fn negative_term(probs: &[f32], targets: &[f32], cols: usize, weight: f32) -> (f64, Vec<f32>) {
    const FLOOR: f64 = 1e-7;
    let mut value = 0.0;
    let mut grad = vec![0.0f32; probs.len()];
    for ((p, y), g) in probs
        .chunks(cols)
        .zip(targets.chunks(cols))
        .zip(grad.chunks_mut(cols))
    {
        if y.iter().all(|&v| v == 0.0) {
            continue;
        }
        // r_k = y_k p_k / (1 − p_k) where the floor is not active, else 0.
        let mut r_sum = 0.0;
        for k in 0..cols {
            let (pk, yk) = (f64::from(p[k]), f64::from(y[k]));
            let q = 1.0 - pk;
            value -= yk * super::arith::ln(q.max(FLOOR));
            let r = if q > FLOOR { yk * pk / q } else { 0.0 };
            g[k] = r as f32;
            r_sum += r;
        }
        for k in 0..cols {
            g[k] = ((f64::from(g[k]) - f64::from(p[k]) * r_sum) * f64::from(weight)) as f32;
        }
    }
    (value, grad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testutil::{all, check_gradients};
    use crate::nn::Network;

    /// Known answer: Q = [[1, 3], [0, -2]], actions [1, 0], targets [2.5, 2]: errors 0.5
    /// (quadratic, 0.125) and −2 (linear, 1.5), mean 0.8125; the gradient flows only into the
    /// taken actions, clamped to ±1, divided by B.
    #[test]
    fn td_huber_known_answer() {
        let dev = crate::nn::Device::default();
        let q: crate::nn::Matrix = dev.tensor_from_vec(vec![1.0, 3.0, 0.0, -2.0], (2, 2));
        let taped = q.clone().leaky_traced();
        let loss = td_huber_loss(Logits::new(taped), &[1, 0], &[2.5, 2.0]);
        assert!((loss.value() - 0.8125).abs() < 1e-9, "{}", loss.value());
        let g = loss.backward().dense.get(&q).as_vec();
        assert_eq!(g, vec![0.0, 0.25, -0.5, 0.0]);
    }

    /// Known answer, weighted: the same batch with weights (2, 0.5): (2·0.125 + 0.5·1.5)/2 =
    /// 0.5; the gradients scale by the weights; unit weights give the unweighted loss exactly.
    #[test]
    fn td_huber_weighted_known_answer() {
        let dev = crate::nn::Device::default();
        let q: crate::nn::Matrix = dev.tensor_from_vec(vec![1.0, 3.0, 0.0, -2.0], (2, 2));
        let loss = td_huber_loss_weighted(
            Logits::new(q.clone().leaky_traced()),
            &[1, 0],
            &[2.5, 2.0],
            &[2.0, 0.5],
        );
        assert!((loss.value() - 0.5).abs() < 1e-12, "{}", loss.value());
        assert_eq!(
            loss.backward().dense.get(&q).as_vec(),
            vec![0.0, 0.5, -0.25, 0.0]
        );
        let ones = td_huber_loss_weighted(
            Logits::new(q.clone().leaky_traced()),
            &[1, 0],
            &[2.5, 2.0],
            &[1.0, 1.0],
        );
        assert_eq!(ones.value(), 0.8125);
    }

    /// Back-propagation through an MLP agrees with finite differences.
    #[test]
    fn td_huber_gradient_matches_finite_differences() {
        let mlp = Network::new(&[2, 4, 3], 0.0, 5);
        let states = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8];
        let actions = [2u32, 0, 1];
        // One small error (quadratic branch) and two large ones (linear branch).
        let targets = [0.1f32, 3.0, -2.5];
        let loss_at =
            |m: &Network| td_huber_loss(m.forward_taped(&states, 3, false), &actions, &targets);
        let grads = loss_at(&mlp).backward();
        let base = mlp.named_parameters();
        let h = 1e-2f32;
        for layer in [0usize, 2] {
            // Parameter `layer` of `named_parameters` is the weight of dense layer `layer / 2`.
            let analytic = mlp.layers[layer / 2].gradients(&grads).0.to_vec();
            for idx in 0..analytic.len() {
                let value_with = |delta: f32| {
                    let mut m = mlp.clone();
                    let mut values: Vec<Vec<f32>> =
                        base.iter().map(|(_, _, v)| v.clone()).collect();
                    values[layer][idx] += delta;
                    m.set_parameters(values);
                    loss_at(&m).value()
                };
                let numeric = (value_with(h) - value_with(-h)) / (2.0 * f64::from(h));
                assert!(
                    (numeric - f64::from(analytic[idx])).abs() < 2e-3,
                    "param {layer}[{idx}]: {numeric} vs {}",
                    analytic[idx]
                );
            }
        }
    }

    /// UWAC's weighted TD loss through an MLP (both Huber branches, a zero weight included)
    /// against finite differences.
    #[test]
    fn td_huber_weighted_gradient_matches_finite_differences() {
        let mlp = Network::new(&[2, 4, 3], 0.0, 9);
        let states = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8];
        check_gradients(
            &mlp,
            |m| {
                td_huber_loss_weighted(
                    m.forward_taped(&states, 3, false),
                    &[2, 0, 1],
                    &[0.1, 3.0, -2.5],
                    &[1.5, 0.0, 0.4],
                )
            },
            1e-3,
            2e-3,
            all,
        );
    }

    fn leaf(values: Vec<f32>, shape: (usize, usize)) -> (crate::nn::Matrix, Logits) {
        let dev = crate::nn::Device::default();
        let t: crate::nn::Matrix = dev.tensor_from_vec(values, shape);
        let taped = t.clone().leaky_traced();
        (t, Logits::new(taped))
    }

    /// Known answer: y = [[1, 2], [3, 4]], t = [[0, 2], [1, 1]], column weights (1, 0.5), row
    /// weights (1, 2): (1·1 + 2·(4 + 0.5·9))/2 = 9; gradient 2·r·c·(y − t)/B.
    #[test]
    fn mse_known_answer() {
        let (y, out) = leaf(vec![1.0, 2.0, 3.0, 4.0], (2, 2));
        let weights = MseWeights {
            columns: Some(&[1.0, 0.5]),
            rows: Some(&[1.0, 2.0]),
        };
        let loss = mse_loss(out, &[0.0, 2.0, 1.0, 1.0], weights);
        assert_eq!(loss.value(), 9.0);
        assert_eq!(loss.backward().dense.get(&y).as_vec(), [1.0, 0.0, 4.0, 3.0]);
        // Unweighted: (1 + 0 + 4 + 9)/2, not divided by the 2 columns.
        let (_, out) = leaf(vec![1.0, 2.0, 3.0, 4.0], (2, 2));
        let loss = mse_loss(out, &[0.0, 2.0, 1.0, 1.0], MseWeights::default());
        assert_eq!(loss.value(), 7.0);
    }

    /// Known answer: z = [[1, −2], [3, 0]]: mean(z²) = 14/4, gradient 2z/4.
    #[test]
    fn square_penalty_known_answer() {
        let (z, out) = leaf(vec![1.0, -2.0, 3.0, 0.0], (2, 2));
        let loss = square_penalty(out);
        assert_eq!(loss.value(), 3.5);
        assert_eq!(
            loss.backward().dense.get(&z).as_vec(),
            [0.5, -1.0, 1.5, 0.0]
        );
    }

    /// Known answer for `2·penalty(z) + 0.5·mse(y) + penalty(y)` on two leaves: values and
    /// gradients add and scale; a fork sends both of its losses' gradients into one tensor.
    #[test]
    fn sums_and_scalings_known_answer() {
        let (z, zo) = leaf(vec![1.0, -2.0], (1, 2));
        let (y, yo) = leaf(vec![3.0, 1.0], (1, 2));
        let (y1, y2) = yo.fork();
        let loss = 2.0 * square_penalty(zo)
            + mse_loss(y1, &[1.0, 1.0], MseWeights::default()) * 0.5
            + square_penalty(y2);
        // 2·(1 + 4)/2 + 0.5·(4 + 0) + (9 + 1)/2.
        assert_eq!(loss.value(), 5.0 + 2.0 + 5.0);
        assert_eq!(loss.negative_sum(), 0.0);
        let grads = loss.backward();
        assert_eq!(grads.dense.get(&z).as_vec(), [2.0, -4.0]);
        // 0.5·2·(y − t) + y.
        assert_eq!(grads.dense.get(&y).as_vec(), [5.0, 1.0]);
    }

    /// The MSE (with column and row weights) through an MLP against finite differences.
    #[test]
    fn mse_gradient_matches_finite_differences() {
        let mlp = Network::new(&[3, 5, 4], 0.0, 2);
        let x = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8];
        let t = [0.1f32, -0.4, 0.9, 0.0, 1.0, 0.3, -0.2, 0.5];
        let weights = MseWeights {
            columns: Some(&[1.0, 2.0, 0.5, 0.0]),
            rows: Some(&[0.5, 1.5]),
        };
        check_gradients(
            &mlp,
            |m| mse_loss(m.forward_taped(&x, 2, false), &t, weights),
            1e-3,
            2e-3,
            all,
        );
    }

    /// The penalty through an MLP against finite differences.
    #[test]
    fn square_penalty_gradient_matches_finite_differences() {
        let mlp = Network::new(&[3, 5, 4], 0.0, 6);
        let x = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8, 1.0, 0.0, -2.0];
        check_gradients(
            &mlp,
            |m| square_penalty(m.forward_taped(&x, 3, false)),
            1e-3,
            2e-3,
            all,
        );
    }

    /// BCQ's imitation loss on one network's logits, `CE + 1e-2·mean(z²)` through a fork,
    /// scaled by 3, plus 0.5 × the TD loss of a second forward pass of the same network:
    /// finite differences through a convolutional torso and the dense layers.
    #[test]
    fn sum_and_scaling_gradients_match_finite_differences() {
        let arch = crate::nn::Architecture {
            input_shape: vec![1, 6, 6],
            conv: vec![crate::nn::ConvSpec {
                out_channels: 3,
                kernel: 3,
                stride: 1,
            }],
            hidden: vec![5],
            outputs: 3,
            dropout: 0.0,
        };
        let net = Network::build(&arch, 8).unwrap();
        let x: Vec<f32> = (0..2 * 36).map(|i| ((i as f32) * 0.61).cos()).collect();
        let x2: Vec<f32> = (0..36).map(|i| ((i as f32) * 0.29).sin()).collect();
        let loss = |m: &Network| {
            let (g, g_again) = m.forward_taped(&x, 2, false).fork();
            let imitation = LossGraph::new(g, &[2, 0], PositiveKind::Ce).finish(None)
                + 1e-2 * square_penalty(g_again);
            3.0 * imitation + td_huber_loss(m.forward_taped(&x2, 1, false), &[1], &[0.4]) * 0.5
        };
        check_gradients(&net, loss, 1e-3, 2e-3, all);
        // The value is the weighted sum of the parts'.
        let parts = {
            let logits = net.forward_taped(&x, 2, false);
            let values = logits.values();
            let ce = LossGraph::new(logits, &[2, 0], PositiveKind::Ce)
                .finish(None)
                .value();
            let pen = values.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>() / 6.0;
            let td = td_huber_loss(net.forward_taped(&x2, 1, false), &[1], &[0.4]).value();
            3.0 * (ce + 1e-2 * pen) + 0.5 * td
        };
        let total = loss(&net).value();
        assert!((total - parts).abs() < 1e-9, "{total} vs {parts}");
    }
}
