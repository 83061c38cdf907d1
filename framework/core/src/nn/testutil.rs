//! Test helpers: a parameter set's gradients in `named_parameters` order, and their check
//! against central finite differences of a loss.

use super::adam::sealed::ParameterSet;
use super::{Architecture, ConvSpec, Grads, Loss, MultiHead, Network};

/// A parameter set whose values tests can read and replace.
pub(crate) trait TestParams: ParameterSet + Clone {
    /// `(name, shape, values)` of every parameter tensor, in `parameter_lens` order.
    fn params(&self) -> Vec<(String, Vec<usize>, Vec<f32>)>;
    /// Replace every parameter (values in [`TestParams::params`] order).
    fn set_params(&mut self, values: Vec<Vec<f32>>);
}

impl TestParams for Network {
    fn params(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        self.named_parameters()
    }
    fn set_params(&mut self, values: Vec<Vec<f32>>) {
        self.set_parameters(values);
    }
}

impl TestParams for MultiHead {
    fn params(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        self.named_parameters()
    }
    fn set_params(&mut self, values: Vec<Vec<f32>>) {
        self.set_parameters(values);
    }
}

/// The gradient of every parameter tensor of `set` in `grads`, in `named_parameters` order
/// (read through the optimiser's path, on a clone, which shares the parameters' identities).
pub(crate) fn gradients_of<P: TestParams>(set: &P, grads: &Grads) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    set.clone()
        .update_parameters(grads, &mut |_, g| out.push(g.to_vec()));
    out
}

/// Asserts that the gradient of `loss` in every parameter of `set` that `pick(len)` selects
/// (indices of a tensor of `len` values) equals the central finite difference with step `h`
/// within `tol`; returns the number of values checked.
pub(crate) fn check_gradients<P: TestParams>(
    set: &P,
    loss: impl Fn(&P) -> Loss,
    h: f32,
    tol: f64,
    pick: impl Fn(usize) -> Vec<usize>,
) -> usize {
    let analytic = gradients_of(set, &loss(set).backward());
    let params = set.params();
    assert_eq!(analytic.len(), params.len());
    let mut checked = 0;
    for (p, (name, _, values)) in params.iter().enumerate() {
        assert_eq!(analytic[p].len(), values.len(), "{name}");
        for j in pick(values.len()) {
            let at = |delta: f32| {
                let mut all: Vec<Vec<f32>> = params.iter().map(|(_, _, v)| v.clone()).collect();
                all[p][j] += delta;
                let mut m = set.clone();
                m.set_params(all);
                loss(&m).value()
            };
            let numeric = (at(h) - at(-h)) / (2.0 * f64::from(h));
            let got = f64::from(analytic[p][j]);
            assert!(
                (numeric - got).abs() < tol,
                "{name}[{j}]: finite difference {numeric}, gradient {got}"
            );
            checked += 1;
        }
    }
    checked
}

/// Every index of a tensor of `len` values.
pub(crate) fn all(len: usize) -> Vec<usize> {
    (0..len).collect()
}

/// About five indices spread over a tensor of `len` values.
pub(crate) fn some(len: usize) -> Vec<usize> {
    (0..len).step_by(len.div_ceil(5)).collect()
}

/// The small convolutional torso the tests use on `2 × 8 × 8` inputs: 4 filters 3×3 with
/// stride 2, then 3 filters 2×2 with stride 1 (a `3 × 2 × 2` output, 12 features).
pub(crate) fn small_torso() -> Vec<ConvSpec> {
    vec![
        ConvSpec {
            out_channels: 4,
            kernel: 3,
            stride: 2,
        },
        ConvSpec {
            out_channels: 3,
            kernel: 2,
            stride: 1,
        },
    ]
}

/// [`small_torso`] on `2 × 8 × 8` inputs, a hidden layer of 6 and 3 outputs.
pub(crate) fn small_cnn() -> Architecture {
    Architecture {
        input_shape: vec![2, 8, 8],
        conv: small_torso(),
        hidden: vec![6],
        outputs: 3,
        dropout: 0.0,
    }
}
