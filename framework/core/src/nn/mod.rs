//! The neural-network layer: the only module that names the tensor backend (dfdx 0.13).
//!
//! dfdx's own `Linear`, `Conv2D`, optimisers and checkpoints take compile-time sizes; recipes
//! need run-time widths, depths and image sizes. So this module holds a thin layer of our own
//! over dfdx tensors with run-time shapes: a [`Network`] (an MLP, optionally on a
//! convolutional torso such as [`NATURE_CNN`]), a [`MultiHead`] (one trunk, several named
//! heads), an [`Adam`] over one or several parameter sets, the tensor side of the losses
//! ([`LossGraph`] for CE/GCE/USN, [`td_huber_loss`], [`mse_loss`], [`square_penalty`]; losses
//! add and scale), a plain-Rust greedy [`InferenceMlp`] for fast evaluation, and safetensors
//! checkpoints. Nothing outside `nn` sees a dfdx type, so the backend can be swapped.
//!
//! The dense layers run forward and backward as one recorded operation per stack of layers
//! (`dense.rs`), with dfdx's own arithmetic, and keep their parameters and gradients in plain
//! buffers; dfdx records the losses. Inside [`with_subnormals_flushed`] (how `usn run` trains)
//! the network arithmetic flushes subnormal floats to zero (`flush.rs`). In portable
//! arithmetic, every thread's default ([`arith`]), every matrix product runs on
//! [`portable`]'s kernel of one fixed summation order and the transcendental functions are
//! `libm`'s, so training gives the same bits on every CPU; inside
//! [`with_arithmetic`]`(Arithmetic::Native, …)` the products run on the `gemm` crate's
//! fastest kernels for this CPU.
//!
//! Gradients are keyed by parameter identity: a clone of a network shares its parameters'
//! identities (as dfdx's tensor ids), so a loss computed through a clone gives gradients an
//! optimiser applies to the original as well.

mod adam;
pub mod arith;
mod checkpoint;
mod conv;
mod dense;
mod flush;
mod gemm;
mod inference;
mod loss_graph;
mod multihead;
mod network;
mod ops;
#[cfg(test)]
mod pinned;
pub mod portable;
mod positive;
#[cfg(test)]
pub(crate) mod testutil;

pub use adam::{Adam, AdamConfig, Parameters};
pub use arith::{with_arithmetic, Arithmetic};
pub use conv::{output_shapes, ConvSpec, NATURE_CNN};
pub use flush::with_subnormals_flushed;
pub use inference::InferenceMlp;
pub(crate) use loss_graph::TorsoGraph;
pub use loss_graph::{
    mse_loss, square_penalty, surrogate_loss, td_huber_loss, td_huber_loss_weighted, Grads, Logits,
    Loss, LossGraph, MseWeights, PositiveKind,
};
pub use multihead::{HeadOutputs, HeadSpec, MultiHead, MultiHeadArchitecture};
pub use network::{Activation, Architecture, Network, TorsoKind};

use dfdx::shapes::HasShape;
use dfdx::tensor::{Cpu, OwnedTape, Tensor};

pub(crate) type Device = Cpu;
pub(crate) type Matrix = Tensor<(usize, usize), f32, Cpu>;
pub(crate) type Tape = OwnedTape<f32, Cpu>;
pub(crate) type TapedMatrix = Tensor<(usize, usize), f32, Cpu, Tape>;

/// A fresh identity for a parameter set (a [`Network`] or a [`MultiHead`]), by which
/// [`Grads`] knows which gradients belong to it. Clones keep their original's.
pub(crate) fn new_parameter_key() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

/// Row-wise softmax of a row-major `rows × cols` matrix of logits (numerically stable;
/// `exp` as [`arith::expf`]).
pub fn softmax_rows(logits: &[f32], cols: usize) -> Vec<f32> {
    let mut out = logits.to_vec();
    for row in out.chunks_mut(cols) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let mut z = 0.0;
        for v in row.iter_mut() {
            *v = arith::expf(*v - max);
            z += *v;
        }
        for v in row.iter_mut() {
            *v /= z;
        }
    }
    out
}

/// The values of a contiguous tensor (every tensor `nn` makes: leaves, parameters, the
/// outputs of its operations), by one copy of its buffer; dfdx's `as_vec` walks strided
/// indices one value at a time.
pub(crate) fn values<S: dfdx::shapes::Shape, T>(t: &Tensor<S, f32, Cpu, T>) -> Vec<f32> {
    let mut out = vec![0.0; t.shape().num_elements()];
    t.copy_into(&mut out);
    out
}

/// Index of the largest value (the first one on ties).
pub fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}
