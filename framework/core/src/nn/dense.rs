//! The dense layers: `Linear → ReLU (→ dropout)` per hidden layer, then a linear output
//! layer, run forward and backward as **one** recorded operation per stack of layers.
//!
//! dfdx records every layer as three operations (matrix product, bias, ReLU; four with
//! dropout), each allocating its output, a zeroed gradient buffer and a boxed backward closure,
//! and its element-wise kernels walk generic strided indices. On the paper's small networks
//! that bookkeeping cost more than the arithmetic (issue 14's profile). Here the whole stack is
//! one tape entry: the forward pass keeps its activations in plain buffers, and the backward
//! pass walks them in reverse, writing the input's gradient into dfdx's gradient store and the
//! parameters' into a [`ParamGrads`] (so [`super::Grads`], [`super::Adam`] and every
//! composition of graphs work unchanged).
//!
//! The arithmetic is dfdx's, operation for operation and in the same order, so results are
//! bit-identical to the op-by-op graph (`nn/pinned.rs` pins them):
//! - the products call `gemm` with the arguments dfdx's matmul kernel passes (the same
//!   operand strides, accumulation into zeroed buffers, `Parallelism::Rayon(threads)`; on the
//!   calling thread alone inside [`super::with_subnormals_flushed`]);
//! - ReLU is `max(x, 0)` forward and `0 + [x > 0]·g` backward;
//! - the bias is added row by row after the product, its gradient summed over rows in order;
//! - dropout draws its seed from the device generator as dfdx's does and replays dfdx's mask
//!   (`StdRng` from that seed, one Bernoulli draw per value in order): forward `x / (1 − p)`
//!   or 0, backward `0 + (1/(1 − p) or 0)·g`.

use super::gemm::{matmul, Threads};
use super::Device;
use dfdx::shapes::HasShape;
use dfdx::tensor::{PutTape, RandomU64, SplitTape, Tape, Tensor, TensorFromVec};
use rand::SeedableRng;
use rand_distr::Distribution;
use std::sync::Arc;

/// One fully connected layer: `y = x·W + b`, `W: in × out` (row-major).
///
/// The values live in plain buffers, which the forward pass reads and its tape shares without
/// copying; Adam writes them in place (copy-on-write while a recorded pass still holds them).
/// Their gradients are accumulated in a [`ParamGrads`] under the layer's identity `id`, which a
/// clone shares: a loss computed through a clone gives gradients the original's optimiser
/// applies.
#[derive(Clone, Debug)]
pub(crate) struct Dense {
    pub(crate) w: Arc<Vec<f32>>,
    pub(crate) b: Arc<Vec<f32>>,
    dims: (usize, usize),
    /// The layer's identity in [`ParamGrads`] (see [`super::new_parameter_key`]).
    pub(crate) id: u64,
}

impl Dense {
    /// A `fan_in → fan_out` layer, weights then biases drawn by `draw(count, 1/√fan_in)`.
    pub(crate) fn new(
        (fan_in, fan_out): (usize, usize),
        draw: &mut impl FnMut(usize, f32) -> Vec<f32>,
    ) -> Self {
        let bound = 1.0 / (fan_in as f32).sqrt();
        let w = draw(fan_in * fan_out, bound);
        let b = draw(fan_out, bound);
        Dense {
            w: Arc::new(w),
            b: Arc::new(b),
            dims: (fan_in, fan_out),
            id: super::new_parameter_key(),
        }
    }

    /// Replace the values (same shapes), under a new identity: the layer no longer shares its
    /// gradients with its clones.
    ///
    /// # Panics
    /// If a length differs.
    pub(crate) fn set(&mut self, w: Vec<f32>, b: Vec<f32>) {
        let (fi, fo) = self.dims;
        assert_eq!(
            w.len(),
            fi * fo,
            "{} weights for a {fi} × {fo} layer",
            w.len()
        );
        assert_eq!(b.len(), fo, "{} biases for {fo} outputs", b.len());
        self.w = Arc::new(w);
        self.b = Arc::new(b);
        self.id = super::new_parameter_key();
    }

    /// `(fan_in, fan_out)`.
    pub(crate) fn dims(&self) -> (usize, usize) {
        self.dims
    }

    /// The gradients `(∂L/∂W, ∂L/∂b)` in `grads`.
    ///
    /// # Panics
    /// If the layer took no part in the loss.
    pub(crate) fn gradients<'g>(&self, grads: &'g super::Grads) -> (&'g [f32], &'g [f32]) {
        let (w, b) = grads
            .params
            .get(&self.id)
            .expect("no gradient for a dense layer that took part in the loss");
        (w, b)
    }

    /// Calls `update(values, gradient)` on the weights, then the biases, with their gradients
    /// in `grads` (Adam).
    pub(crate) fn update(
        &mut self,
        grads: &super::Grads,
        update: &mut dyn FnMut(&mut [f32], &[f32]),
    ) {
        let (gw, gb) = self.gradients(grads);
        update(Arc::<Vec<f32>>::make_mut(&mut self.w), gw);
        update(Arc::<Vec<f32>>::make_mut(&mut self.b), gb);
    }
}

/// The dense layers' gradients of one back-propagation, by layer identity: `(∂L/∂W, ∂L/∂b)`.
///
/// [`super::Loss::backward`] opens one for the calling thread ([`ParamGrads::collect`]); the
/// recorded dense operations accumulate into it as they run, in the order dfdx runs them, just
/// as they would into dfdx's own gradient buffers (kept out of those to spare a zeroed buffer
/// and two copies of every gradient per step).
#[derive(Default)]
pub(crate) struct ParamGrads(std::collections::HashMap<u64, (Vec<f32>, Vec<f32>)>);

thread_local! {
    static OPEN: std::cell::RefCell<Option<ParamGrads>> = const { std::cell::RefCell::new(None) };
}

impl ParamGrads {
    /// Runs `backward` (dfdx's back-propagation) with a store open on this thread and returns
    /// its result with the store.
    pub(crate) fn collect<R>(backward: impl FnOnce() -> R) -> (R, ParamGrads) {
        let outer = OPEN.with(|o| o.replace(Some(ParamGrads::default())));
        let result = backward();
        let grads = OPEN.with(|o| std::mem::replace(&mut *o.borrow_mut(), outer));
        (result, grads.expect("the store opened above"))
    }

    /// Calls `f` with the zero-initialised gradients of layer `id` (`fan_in × fan_out`
    /// weights, `fan_out` biases) in the open store.
    ///
    /// # Panics
    /// Outside [`ParamGrads::collect`].
    pub(crate) fn with<R>(
        id: u64,
        (fi, fo): (usize, usize),
        f: impl FnOnce(&mut [f32], &mut [f32]) -> R,
    ) -> R {
        OPEN.with(|o| {
            let mut open = o.borrow_mut();
            let store = open
                .as_mut()
                .expect("dense gradients are accumulated inside Loss::backward");
            let (w, b) = store
                .0
                .entry(id)
                .or_insert_with(|| (vec![0.0; fi * fo], vec![0.0; fo]));
            f(w, b)
        })
    }

    /// The gradients of layer `id`, if it took part.
    pub(crate) fn get(&self, id: &u64) -> Option<&(Vec<f32>, Vec<f32>)> {
        self.0.get(id)
    }
}

/// Dropout of probability `p` with dfdx's mask for `seed`: each value in order is zeroed
/// with probability `p` (one Bernoulli draw each).
struct Mask {
    seed: u64,
    p: f64,
}

impl Mask {
    fn draws(&self) -> impl FnMut() -> bool {
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.seed);
        let dist = rand_distr::Bernoulli::new(self.p).expect("dropout in [0, 1)");
        move || dist.sample(&mut rng)
    }

    /// Forward, in place: `x / (1 − p)` or 0.
    fn apply(&self, x: &mut [f32]) {
        let keep = (1.0 - self.p) as f32;
        let mut dropped = self.draws();
        for v in x {
            *v = if dropped() { 0.0 } else { *v / keep };
        }
    }

    /// Backward, in place: `0 + (1/(1 − p) or 0)·g`.
    fn backward(&self, g: &mut [f32]) {
        let scale = (1.0 - self.p).recip() as f32;
        let mut dropped = self.draws();
        for v in g {
            *v = 0.0 + if dropped() { 0.0 } else { scale } * *v;
        }
    }
}

/// What the backward pass needs of one layer: its input (after the previous layer's dropout),
/// its weights, where its output after ReLU (before dropout) is when it has one, and its
/// dropout mask.
struct LayerTape {
    input: Vec<f32>,
    w: Arc<Vec<f32>>,
    dims: (usize, usize),
    relu_output: ReluOutput,
    mask: Option<Mask>,
}

/// Where the backward pass reads a layer's output after its ReLU.
enum ReluOutput {
    /// No ReLU (the output layer).
    None,
    /// A copy of its own: dropout changed the values the next layer received, or no layer
    /// follows.
    Kept(Vec<f32>),
    /// The next layer's input, the same values (no dropout).
    NextInput,
}

/// `x` through `layers` (`x·W + b` each), with a ReLU (then dropout of probability `p` when
/// `dropout = Some(p)`) after every layer but the last, and after the last too when
/// `activate_last`. Recorded as one operation on `x`'s tape; `input_gradient` says whether
/// `x`'s gradient is wanted (another network's outputs, a torso's features), or `x` is a
/// constant batch whose gradient nobody reads.
pub(crate) fn dense_forward<T>(
    x: Tensor<(usize, usize), f32, Device, T>,
    layers: &[Dense],
    activate_last: bool,
    dropout: Option<f32>,
    input_gradient: bool,
) -> Tensor<(usize, usize), f32, Device, T>
where
    T: Tape<f32, Device>,
{
    super::flush::region(move || {
        if layers.is_empty() {
            return x;
        }
        let (n, width) = *x.shape();
        assert_eq!(
            width,
            layers[0].dims().0,
            "{width} input columns for a layer of {}",
            layers[0].dims().0
        );
        let (x, mut tape) = x.split_tape();
        let dev = x.device().clone();
        let record = T::OWNS_TAPE;
        let last = layers.len() - 1;
        let mut a = super::values(&x);
        let mut saved = Vec::with_capacity(if record { layers.len() } else { 0 });
        for (i, layer) in layers.iter().enumerate() {
            let (fi, fo) = layer.dims();
            let mut z = vec![0.0f32; n * fo];
            matmul(
                (n, fi, fo),
                false,
                &a,
                [fi, 1],
                &layer.w,
                [fo, 1],
                &mut z,
                [fo, 1],
                Threads::AsDfdx,
            );
            for row in z.chunks_mut(fo) {
                for (v, &bj) in row.iter_mut().zip(layer.b.iter()) {
                    *v += bj;
                }
            }
            let activated = i < last || activate_last;
            let mut relu_output = ReluOutput::None;
            let mut mask = None;
            if activated {
                z.iter_mut().for_each(|v| *v = v.max(0.0));
                if let Some(p) = dropout {
                    let m = Mask {
                        seed: dev.random_u64(),
                        p: f64::from(p),
                    };
                    if record {
                        relu_output = ReluOutput::Kept(z.clone());
                    }
                    m.apply(&mut z);
                    mask = Some(m);
                } else if record {
                    relu_output = if i < last {
                        ReluOutput::NextInput
                    } else {
                        ReluOutput::Kept(z.clone())
                    };
                }
            }
            let input = std::mem::replace(&mut a, z);
            if record {
                saved.push(LayerTape {
                    input,
                    w: layer.w.clone(),
                    dims: (fi, fo),
                    relu_output,
                    mask,
                });
            }
        }
        let fo = layers[last].dims().1;
        let out = dev.tensor_from_vec(a, (n, fo));
        if record {
            let x_ghost = x.ghost();
            let out_ghost = out.ghost();
            let ids: Vec<u64> = layers.iter().map(|l| l.id).collect();
            tape.add_backward_op(move |grads| {
                let mut g: Vec<f32> = grads.get_or_alloc_mut(&out_ghost)?.to_vec();
                for (i, (layer, &id)) in saved.iter().zip(&ids).enumerate().rev() {
                    let (fi, fo) = layer.dims;
                    if let Some(m) = &layer.mask {
                        m.backward(&mut g);
                    }
                    let relu_output = match &layer.relu_output {
                        ReluOutput::None => None,
                        ReluOutput::Kept(r) => Some(r),
                        ReluOutput::NextInput => Some(&saved[i + 1].input),
                    };
                    match relu_output {
                        Some(r) => {
                            for (gi, &ri) in g.iter_mut().zip(r) {
                                *gi = 0.0 + if ri > 0.0 { 1.0 } else { 0.0 } * *gi;
                            }
                        }
                        // The bias's input gradient, `0 + g`, as dfdx accumulates it.
                        None => g.iter_mut().for_each(|gi| *gi += 0.0),
                    }
                    // dfdx's matmul backward: ∂x += g·Wᵀ, then ∂W += xᵀ·g.
                    let grad_input = |gx: &mut [f32]| {
                        matmul(
                            (n, fo, fi),
                            true,
                            &g,
                            [fo, 1],
                            &layer.w,
                            [1, fo],
                            gx,
                            [fi, 1],
                            Threads::AsDfdx,
                        )
                    };
                    let next = if i > 0 {
                        let mut gx = vec![0.0f32; n * fi];
                        grad_input(&mut gx);
                        Some(gx)
                    } else {
                        if input_gradient {
                            grad_input(grads.get_or_alloc_mut(&x_ghost)?);
                        }
                        None
                    };
                    ParamGrads::with(id, (fi, fo), |gw, gb| {
                        for row in g.chunks(fo) {
                            for (d, &gi) in gb.iter_mut().zip(row) {
                                *d += gi;
                            }
                        }
                        matmul(
                            (fi, n, fo),
                            true,
                            &layer.input,
                            [1, fi],
                            &g,
                            [fo, 1],
                            gw,
                            [fo, 1],
                            Threads::AsDfdx,
                        );
                    });
                    if let Some(gx) = next {
                        g = gx;
                    }
                }
                Ok(())
            });
        }
        out.put_tape(tape)
    })
}
