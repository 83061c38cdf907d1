//! The positive term of the action losses (method §4: CE `−ln p_a`, or GCE `(1 − p_a^q)/q`),
//! summed over the batch, as **one** recorded operation of the graph.
//!
//! [`super::LossGraph`] used to build it from dfdx operations: `log_softmax` (an off-tape
//! row maximum, then `exp`, a row sum, `ln`, a broadcast subtraction), a product with the
//! labels' one-hot rows, a row sum, the CE or GCE arithmetic and the batch sum: about ten
//! operations, each with its tensor, its zeroed gradient buffer and its boxed closure, which
//! cost a small network's training step more than its matrix products. This operation does
//! the same arithmetic in the same order, value by value (`x.max`, `exp`, sums from `+0`,
//! `ln`, gradients accumulated from zero as `+= df·g` as dfdx's kernels do; a product by
//! ±1 is written as the sign it is, which is exact), so every loss,
//! probability and gradient is bit-identical to that graph's (pinned in `nn/pinned.rs`).
//! It also gives the softmax probabilities `e_ij / s_i` that [`super::softmax_rows`]
//! computes, from the same exponentials and sums.

use super::{PositiveKind, Tape, TapedMatrix};
use dfdx::shapes::{HasShape, Rank0};
use dfdx::tensor::{Cpu, PutTape, SplitTape, Tape as _, Tensor, TensorFromVec};

/// What [`positive_sum`] gives: the graph's node, and the values read off it.
pub(crate) struct Positive {
    /// `Σ_i L_pos,i`, recorded.
    pub(crate) sum: Tensor<Rank0, f32, Cpu, Tape>,
    /// `L_pos,i` for every row.
    pub(crate) per_sample: Vec<f32>,
    /// The softmax probabilities, row-major.
    pub(crate) probs: Vec<f32>,
}

/// `Σ_i L_pos,i` of `logits` (`B × K`) against `labels` (one per row, as
/// [`super::LossGraph::new`] checks), recorded as one operation whose backward pass adds
/// `∂/∂z` of its output's gradient onto the logits' gradient.
pub(crate) fn positive_sum(logits: TapedMatrix, labels: &[u32], kind: PositiveKind) -> Positive {
    let (rows, cols) = *logits.shape();
    let (z, mut tape) = logits.split_tape();
    let zv = super::values(&z);
    // Saved for the backward pass: the exponentials e_ij = exp(z_ij − m_i), their row sums
    // s_i, and (GCE) exp(q·ln p_a) per row.
    let mut e = vec![0.0f32; rows * cols];
    let mut s = vec![0.0f32; rows];
    let mut gce_exp = Vec::new();
    let mut per_sample = Vec::with_capacity(rows);
    let mut probs = vec![0.0f32; rows * cols];
    for i in 0..rows {
        let row = &zv[i * cols..(i + 1) * cols];
        let label = labels[i] as usize;
        assert!(label < cols, "label {label} of {cols} outputs");
        // log_softmax: tm = z − max (off the tape), ln Σ exp(tm), tm − that.
        let m = row.iter().fold(f32::NEG_INFINITY, |t, &x| t.max(x));
        let ei = &mut e[i * cols..(i + 1) * cols];
        let mut si = 0.0f32;
        for (ej, &x) in ei.iter_mut().zip(row) {
            *ej = super::arith::expf(x - m);
            si += *ej;
        }
        s[i] = si;
        let l = super::arith::lnf(si);
        // The row sum of log_softmax ⊙ one-hot, every column multiplied as dfdx does.
        let mut r = 0.0f32;
        for (j, &x) in row.iter().enumerate() {
            r += ((x - m) - l) * if j == label { 1.0 } else { 0.0 };
        }
        per_sample.push(match kind {
            PositiveKind::Ce => -r,
            PositiveKind::Gce { q } => {
                let d = super::arith::expf(r * q);
                gce_exp.push(d);
                (-d + 1.0) * (1.0 / q)
            }
        });
        for (p, &ej) in probs[i * cols..(i + 1) * cols].iter_mut().zip(ei.iter()) {
            *p = ej / si;
        }
    }
    let mut total = 0.0f32;
    for &v in &per_sample {
        total += v;
    }
    let dev = z.device().clone();
    let out = dev.tensor_from_vec(vec![total * 1.0], ());
    let (z_ghost, out_ghost) = (z.ghost(), out.ghost());
    let labels = labels.to_vec();
    tape.add_backward_op(move |grads| {
        let g_sum = grads.get_or_alloc_mut(&out_ghost)?[0];
        let gz = grads.get_or_alloc_mut(&z_ghost)?;
        for i in 0..rows {
            // The batch sum, then CE's negation or GCE's chain: each gradient from zero.
            let d_per = 0.0 + g_sum * 1.0;
            let d_r = match kind {
                PositiveKind::Ce => 0.0 - d_per,
                PositiveKind::Gce { q } => {
                    let d_scaled = 0.0 + (1.0 / q) * d_per;
                    let d_plus_one = 0.0 + 1.0 * d_scaled;
                    let d_exp = 0.0 - d_plus_one;
                    let d_product = 0.0 + gce_exp[i] * d_exp;
                    0.0 + q * d_product
                }
            };
            let gzi = &mut gz[i * cols..(i + 1) * cols];
            // Through the one-hot product and the subtraction tm − ln s: the logits get
            // `1·d_lp`, ln s gets `−1·d_lp` summed over the row.
            let mut d_ln = 0.0f32;
            for (j, g) in gzi.iter_mut().enumerate() {
                let d_masked = 0.0 + d_r;
                let onehot = if j == labels[i] as usize { 1.0 } else { 0.0 };
                let d_lp = 0.0 + onehot * d_masked;
                *g += 1.0 * d_lp;
                d_ln += -d_lp;
            }
            // ln, the row sum, exp (whose derivative is its output).
            let d_s = 0.0 + s[i].recip() * d_ln;
            for (g, &ej) in gzi.iter_mut().zip(&e[i * cols..(i + 1) * cols]) {
                let d_e = 0.0 + d_s;
                *g += ej * d_e;
            }
        }
        Ok(())
    });
    Positive {
        sum: out.put_tape(tape),
        per_sample,
        probs,
    }
}
