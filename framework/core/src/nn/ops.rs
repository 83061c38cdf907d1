//! Operations on recorded outputs ([`Logits`]) that build a larger graph out of smaller ones:
//! concatenating two outputs (or an output and constant columns) side by side, and their
//! difference. With [`super::Network::forward_from`], which continues a graph through a
//! dense network, they compose networks whose input is another network's output — e.g. the
//! ICM's forward and inverse models on top of its feature net (method §6), where the gradient
//! of every loss flows back into the feature net.

use super::Logits;
use dfdx::shapes::Axis;
use dfdx::tensor::TensorFromVec;
use dfdx::tensor_ops::TryConcatAlong;

impl Logits {
    /// `[self, other]`: the rows of both side by side (`B × (K₁ + K₂)`); gradients flow into
    /// both.
    ///
    /// # Panics
    /// If the batch sizes differ.
    pub fn concat(self, other: Logits) -> Logits {
        let (rows, _) = self.shape();
        assert_eq!(
            other.shape().0,
            rows,
            "concatenating outputs of {} and {rows} rows",
            other.shape().0
        );
        let Logits { t: a, pending: pa } = self;
        let Logits { t: b, pending: pb } = other;
        Logits {
            t: (a, b).concat_along(Axis::<1>),
            pending: pa.merge(pb),
        }
    }

    /// `[self, c]` with the constant row-major `B × cols` matrix `c` (no gradient), e.g. a
    /// one-hot encoding of actions.
    ///
    /// # Panics
    /// If `c` does not have `B × cols` values.
    pub fn concat_constant(self, c: &[f32], cols: usize) -> Logits {
        let (rows, _) = self.shape();
        assert_eq!(
            c.len(),
            rows * cols,
            "{} constant values for {rows} rows of {cols}",
            c.len()
        );
        let Logits { t, pending } = self;
        let constant = t.device().tensor_from_vec(c.to_vec(), (rows, cols));
        Logits {
            t: (t, constant).concat_along(Axis::<1>),
            pending,
        }
    }
}

impl std::ops::Sub for Logits {
    type Output = Logits;

    /// `self − rhs`, element by element; gradients flow into both.
    ///
    /// # Panics
    /// If the shapes differ.
    fn sub(self, rhs: Logits) -> Logits {
        assert_eq!(
            self.shape(),
            rhs.shape(),
            "subtracting outputs of different shapes"
        );
        let Logits { t: a, pending: pa } = self;
        let Logits { t: b, pending: pb } = rhs;
        Logits {
            t: a - b,
            pending: pa.merge(pb),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::nn::testutil::{all, check_gradients};
    use crate::nn::{mse_loss, square_penalty, LossGraph, MseWeights, Network, PositiveKind};

    /// Known answer: concatenation and difference of two networks' outputs on fixed inputs
    /// equal the same arithmetic on their values.
    #[test]
    fn values_are_the_arithmetic_of_the_parts() {
        let a = Network::new(&[2, 3, 2], 0.0, 1);
        let b = Network::new(&[2, 3, 2], 0.0, 2);
        let x = [0.5f32, -1.0, 1.5, 0.25];
        let (va, vb) = (a.logits(&x, 2, false), b.logits(&x, 2, false));
        let cat = a
            .forward_taped(&x, 2, false)
            .concat(b.forward_taped(&x, 2, false));
        assert_eq!(cat.shape(), (2, 4));
        assert_eq!(
            cat.values(),
            [va[0], va[1], vb[0], vb[1], va[2], va[3], vb[2], vb[3]]
        );
        let with_c = a
            .forward_taped(&x, 2, false)
            .concat_constant(&[7.0, 8.0, 9.0, 10.0, 11.0, 12.0], 3);
        assert_eq!(
            with_c.values(),
            [va[0], va[1], 7.0, 8.0, 9.0, va[2], va[3], 10.0, 11.0, 12.0]
        );
        let d = a.forward_taped(&x, 2, false) - b.forward_taped(&x, 2, false);
        let want: Vec<f32> = va.iter().zip(&vb).map(|(p, q)| p - q).collect();
        assert_eq!(d.values(), want);
    }

    /// Networks on top of another, in the ICM's shape (method §6): `fwd(concat(φ(x), onehot))`
    /// regressed onto `φ(x')` and `inv(concat(φ(x), φ(x')))` classified, `φ` appearing in
    /// four places. Finite differences of every parameter of all three networks.
    #[test]
    fn gradients_through_stacked_networks_match_finite_differences() {
        let phi = Network::new(&[3, 4, 2], 0.0, 3);
        let fwd = Network::new(&[4, 5, 2], 0.0, 4);
        let inv = Network::new(&[4, 5, 3], 0.0, 5);
        let x = [0.5f32, -1.0, 1.5, 0.25, -0.3, 0.8];
        let x2 = [0.1f32, 0.7, -0.4, 1.2, 0.0, -0.9];
        let onehot = [1.0f32, 0.0, 0.0, 1.0];
        let loss = |phi: &Network, fwd: &Network, inv: &Network| {
            let (f, f_again) = phi.forward_taped(&x, 2, false).fork();
            let (f2, f2_again) = phi.forward_taped(&x2, 2, false).fork();
            let pred = fwd.forward_from(f.concat_constant(&onehot, 2), false);
            let logits = inv.forward_from(f_again.concat(f2), false);
            let ce = LossGraph::new(logits, &[2, 0], PositiveKind::Ce).finish(None);
            let (pred, pred_again) = pred.fork();
            let dist = mse_loss(pred - f2_again, &[0.0; 4], MseWeights::default());
            ce + 0.5 * dist + 0.1 * square_penalty(pred_again)
        };
        check_gradients(&phi, |m| loss(m, &fwd, &inv), 1e-3, 2e-3, all);
        check_gradients(&fwd, |m| loss(&phi, m, &inv), 1e-3, 2e-3, all);
        check_gradients(&inv, |m| loss(&phi, &fwd, m), 1e-3, 2e-3, all);
    }
}
