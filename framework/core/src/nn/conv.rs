//! Convolutional torsos for image observations: `Conv2d → ReLU` layers (no padding) on a
//! `channels × height × width` input, flattened into the dense head of a [`super::Network`].
//!
//! [`NATURE_CNN`] is the torso of the Nature DQN (Mnih et al. 2015, "Human-level control
//! through deep reinforcement learning", Methods: "The first hidden layer convolves 32 filters
//! of 8 × 8 with stride 4 … The second hidden layer convolves 64 filters of 4 × 4 with stride 2
//! … a third convolutional layer that convolves 64 filters of 3 × 3 with stride 1 … followed by
//! a fully-connected hidden layer of 512 rectifier units"). On 4 × 84 × 84 Atari frames it
//! gives 64 × 7 × 7 = 3 136 features.
//!
//! dfdx 0.13 offers its convolution only on nightly Rust, so the torso computes by itself:
//! each layer is `im2col` then one matrix product (the `gemm` crate, which dfdx's own matrix
//! products use), and [`Torso::backward`] back-propagates by hand from the gradient of the
//! features, which the dense head's dfdx graph provides (see [`super::Grads`]). The gradient
//! is checked against finite differences in the tests.

use super::gemm::{matmul, Threads::Caller};
use serde::{Deserialize, Serialize};

/// One convolution of a torso: `out_channels` square `kernel × kernel` filters applied with
/// `stride`, no padding, followed by a ReLU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConvSpec {
    /// Number of filters (output channels).
    pub out_channels: usize,
    /// Side of the square filter.
    pub kernel: usize,
    /// Step between filter positions.
    pub stride: usize,
}

/// The Nature-DQN torso: 32 × 8×8 / 4, 64 × 4×4 / 2, 64 × 3×3 / 1.
pub const NATURE_CNN: [ConvSpec; 3] = [
    ConvSpec {
        out_channels: 32,
        kernel: 8,
        stride: 4,
    },
    ConvSpec {
        out_channels: 64,
        kernel: 4,
        stride: 2,
    },
    ConvSpec {
        out_channels: 64,
        kernel: 3,
        stride: 1,
    },
];

/// `(channels, height, width)`.
pub type ImageShape = (usize, usize, usize);

/// The `(channels, height, width)` after each layer of `specs` on an input of `input`, or why
/// the input is too small (an image must be at least as large as every filter).
pub fn output_shapes(input: ImageShape, specs: &[ConvSpec]) -> Result<Vec<ImageShape>, String> {
    let mut shape = input;
    let mut out = Vec::with_capacity(specs.len());
    for (i, s) in specs.iter().enumerate() {
        if s.out_channels == 0 || s.kernel == 0 || s.stride == 0 {
            return Err(format!("convolution {i}: sizes must be ≥ 1, got {s:?}"));
        }
        let (_, h, w) = shape;
        if h < s.kernel || w < s.kernel {
            return Err(format!(
                "convolution {i} ({k}×{k} filters) does not fit its {h}×{w} input: the image of \
                 {c}×{ih}×{iw} is too small for this torso",
                k = s.kernel,
                c = input.0,
                ih = input.1,
                iw = input.2
            ));
        }
        shape = (
            s.out_channels,
            (h - s.kernel) / s.stride + 1,
            (w - s.kernel) / s.stride + 1,
        );
        out.push(shape);
    }
    Ok(out)
}

/// One convolution layer's parameters: filters `out × (in·k·k)` row-major (PyTorch's
/// `out × in × k × k`) and a bias per filter.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Conv {
    pub(crate) w: Vec<f32>,
    pub(crate) b: Vec<f32>,
    input: ImageShape,
    output: ImageShape,
    spec: ConvSpec,
}

impl Conv {
    /// `[out, in, k, k]`, PyTorch's layout of the filters.
    pub(crate) fn weight_shape(&self) -> Vec<usize> {
        let k = self.spec.kernel;
        vec![self.spec.out_channels, self.input.0, k, k]
    }

    /// Rows of the unfolded input (`in·k·k`).
    fn patch(&self) -> usize {
        self.input.0 * self.spec.kernel * self.spec.kernel
    }

    /// Output positions per image (`oh·ow`).
    fn positions(&self) -> usize {
        self.output.1 * self.output.2
    }

    /// Calls `f(start, i)` for every row of filter positions of the unfolded image: the entries
    /// `start..start + ow` of `cols` copy the pixels `i, i + s, …, i + (ow − 1)·s` of `x`, i.e.
    /// `cols[(ci·k + ki)·k + kj][oy·ow + ox] = x[ci][oy·s + ki][ox·s + kj]`.
    fn for_each_tap_row(&self, mut f: impl FnMut(usize, usize)) {
        let ((c, h, w), (_, oh, ow)) = (self.input, self.output);
        let (k, s) = (self.spec.kernel, self.spec.stride);
        let mut col = 0;
        for ci in 0..c {
            for ki in 0..k {
                for kj in 0..k {
                    for oy in 0..oh {
                        f(col, (ci * h + oy * s + ki) * w + kj);
                        col += ow;
                    }
                }
            }
        }
    }

    /// Unfold one image `x` onto the end of `cols` (`in·k·k` rows of `oh·ow`), see
    /// [`Conv::for_each_tap_row`].
    fn im2col(&self, x: &[f32], cols: &mut Vec<f32>) {
        let (ow, s) = (self.output.2, self.spec.stride);
        self.for_each_tap_row(|_, i| {
            if s == 1 {
                cols.extend_from_slice(&x[i..i + ow]);
            } else {
                // Chunks of `s` starting at each tap: an exact-size source, so `extend` writes
                // without a capacity check per value.
                cols.extend(x[i..i + (ow - 1) * s + 1].chunks(s).map(|c| c[0]));
            }
        });
    }

    /// `ReLU(W·im2col(x) + b)` for a batch of `n` images, with the unfolded batch.
    fn forward(&self, x: &[f32], n: usize) -> (Vec<f32>, Vec<f32>) {
        let (rows, p, o) = (self.patch(), self.positions(), self.spec.out_channels);
        // Both buffers are written in full before they are read: no zeroing first.
        let mut cols = Vec::with_capacity(n * rows * p);
        let mut out = Vec::with_capacity(n * o * p);
        let in_len = x.len() / n;
        for i in 0..n {
            self.im2col(&x[i * in_len..(i + 1) * in_len], &mut cols);
            for &b in &self.b {
                out.extend(std::iter::repeat_n(b, p));
            }
            let c = &cols[i * rows * p..(i + 1) * rows * p];
            let y = &mut out[i * o * p..(i + 1) * o * p];
            matmul(
                (o, rows, p),
                true,
                &self.w,
                [rows, 1],
                c,
                [p, 1],
                y,
                [p, 1],
                Caller,
            );
        }
        out.iter_mut().for_each(|v| *v = v.max(0.0));
        (cols, out)
    }

    /// The adjoint of [`Conv::im2col`]: add `cols` back onto the image gradient `dx`, entry
    /// by entry in `cols`' order.
    fn col2im(&self, cols: &[f32], dx: &mut [f32]) {
        let (ow, s) = (self.output.2, self.spec.stride);
        self.for_each_tap_row(|start, i| {
            let from = &cols[start..start + ow];
            let row = &mut dx[i..i + (ow - 1) * s + 1];
            for (d, &c) in row.chunks_mut(s).zip(from) {
                d[0] += c;
            }
        });
    }
}

/// A stack of convolutions on images of one shape.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Torso {
    pub(crate) layers: Vec<Conv>,
}

/// What a recorded forward pass keeps for [`Torso::backward`]: per layer, the unfolded input
/// and the (post-ReLU) output of every image of the batch.
pub(crate) struct TorsoTape {
    n: usize,
    cols: Vec<Vec<f32>>,
    outputs: Vec<Vec<f32>>,
}

impl Torso {
    /// A torso of `specs` on `input` images, initialised like PyTorch's `Conv2d` (weights and
    /// biases uniform in `±1/√fan_in`, `fan_in = in·k²`) by `draw(count, bound)`.
    pub(crate) fn new(
        input: ImageShape,
        specs: &[ConvSpec],
        draw: &mut impl FnMut(usize, f32) -> Vec<f32>,
    ) -> Result<Self, String> {
        let shapes = output_shapes(input, specs)?;
        let mut layers = Vec::with_capacity(specs.len());
        let mut shape = input;
        for (&spec, &output) in specs.iter().zip(&shapes) {
            let fan_in = shape.0 * spec.kernel * spec.kernel;
            let bound = 1.0 / (fan_in as f32).sqrt();
            layers.push(Conv {
                w: draw(spec.out_channels * fan_in, bound),
                b: draw(spec.out_channels, bound),
                input: shape,
                output,
                spec,
            });
            shape = output;
        }
        Ok(Self { layers })
    }

    /// Values per input image.
    pub(crate) fn input_len(&self) -> usize {
        let (c, h, w) = self.layers[0].input;
        c * h * w
    }

    /// Features per image (the flattened output of the last layer).
    pub(crate) fn features(&self) -> usize {
        let (c, h, w) = self.layers.last().expect("a torso has layers").output;
        c * h * w
    }

    /// The features of a batch of `n` images (rows of [`Torso::input_len`] values).
    pub(crate) fn forward(&self, x: &[f32], n: usize) -> Vec<f32> {
        self.run(x, n, None)
    }

    /// [`Torso::forward`], keeping what the backward pass needs.
    pub(crate) fn forward_taped(&self, x: &[f32], n: usize) -> (Vec<f32>, TorsoTape) {
        let mut tape = TorsoTape {
            n,
            cols: Vec::with_capacity(self.layers.len()),
            outputs: Vec::with_capacity(self.layers.len()),
        };
        let features = self.run(x, n, Some(&mut tape));
        (features, tape)
    }

    fn run(&self, x: &[f32], n: usize, tape: Option<&mut TorsoTape>) -> Vec<f32> {
        super::flush::region(|| self.run_layers(x, n, tape))
    }

    fn run_layers(&self, x: &[f32], n: usize, mut tape: Option<&mut TorsoTape>) -> Vec<f32> {
        assert_eq!(x.len(), n * self.input_len(), "a batch of {n} images");
        // The previous layer's output, when no tape keeps it.
        let mut previous = Vec::new();
        for (li, layer) in self.layers.iter().enumerate() {
            let input: &[f32] = match (li, tape.as_deref()) {
                (0, _) => x,
                (_, Some(t)) => t.outputs.last().expect("the previous layer's output"),
                (_, None) => &previous,
            };
            let (cols, out) = layer.forward(input, n);
            match tape.as_deref_mut() {
                Some(t) => {
                    t.cols.push(cols);
                    t.outputs.push(out);
                }
                None => previous = out,
            }
        }
        match tape {
            Some(t) => t.outputs.last().expect("a torso has layers").clone(),
            None => previous,
        }
    }

    /// The gradients `(∂L/∂W, ∂L/∂b)` of every layer from `d_features = ∂L/∂features` of the
    /// recorded batch.
    pub(crate) fn backward(
        &self,
        tape: &TorsoTape,
        d_features: &[f32],
    ) -> Vec<(Vec<f32>, Vec<f32>)> {
        let n = tape.n;
        assert_eq!(d_features.len(), n * self.features());
        let mut grads: Vec<(Vec<f32>, Vec<f32>)> = self
            .layers
            .iter()
            .map(|l| (vec![0.0; l.w.len()], vec![0.0; l.b.len()]))
            .collect();
        let mut d_out = d_features.to_vec();
        for (li, layer) in self.layers.iter().enumerate().rev() {
            let (rows, p) = (layer.patch(), layer.positions());
            let o = layer.spec.out_channels;
            // Through the ReLU: zero where the output was clamped.
            for (d, &y) in d_out.iter_mut().zip(&tape.outputs[li]) {
                if y <= 0.0 {
                    *d = 0.0;
                }
            }
            let (dw, db) = &mut grads[li];
            let mut d_in = if li > 0 {
                vec![0.0f32; n * layer.input.0 * layer.input.1 * layer.input.2]
            } else {
                Vec::new()
            };
            let in_len = d_in.len() / n;
            let mut d_cols = vec![0.0f32; rows * p];
            for i in 0..n {
                let dz = &d_out[i * o * p..(i + 1) * o * p];
                let cols = &tape.cols[li][i * rows * p..(i + 1) * rows * p];
                for (g, row) in db.iter_mut().zip(dz.chunks(p)) {
                    *g += row.iter().sum::<f32>();
                }
                // dW (o × rows) += dZ (o × p) · colsᵀ (p × rows).
                matmul(
                    (o, p, rows),
                    true,
                    dz,
                    [p, 1],
                    cols,
                    [1, p],
                    dw,
                    [rows, 1],
                    Caller,
                );
                if li > 0 {
                    // dcols (rows × p) = Wᵀ (rows × o) · dZ (o × p), folded back onto the image.
                    matmul(
                        (rows, o, p),
                        false,
                        &layer.w,
                        [1, rows],
                        dz,
                        [p, 1],
                        &mut d_cols,
                        [p, 1],
                        Caller,
                    );
                    layer.col2im(&d_cols, &mut d_in[i * in_len..(i + 1) * in_len]);
                }
            }
            d_out = d_in;
        }
        grads
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(out_channels: usize, kernel: usize, stride: usize) -> ConvSpec {
        ConvSpec {
            out_channels,
            kernel,
            stride,
        }
    }

    fn torso(input: ImageShape, specs: &[ConvSpec], seed: u64) -> Torso {
        use rand::Rng;
        let mut rng = crate::rng::derived_rng(seed, &["test"]);
        Torso::new(input, specs, &mut |n, b| {
            (0..n).map(|_| rng.gen_range(-b..b)).collect()
        })
        .unwrap()
    }

    #[test]
    fn nature_cnn_on_atari_frames_gives_3136_features() {
        let shapes = output_shapes((4, 84, 84), &NATURE_CNN).unwrap();
        assert_eq!(shapes, vec![(32, 20, 20), (64, 9, 9), (64, 7, 7)]);
        let err = output_shapes((1, 30, 30), &NATURE_CNN).unwrap_err();
        assert!(err.contains("too small"), "{err}");
    }

    /// A hand-computed convolution: a 1×3×3 image, one 2×2 filter, stride 1, then ReLU; and
    /// the same filter with stride 2 on a 1×4×4 image.
    #[test]
    fn convolution_known_answers() {
        let mut t = torso((1, 3, 3), &[spec(1, 2, 1)], 0);
        t.layers[0].w = vec![1.0, 0.0, 0.0, -1.0];
        t.layers[0].b = vec![0.5];
        // x = [[5 2 3] [4 1 6] [7 0 8]]; out[i][j] = ReLU(x[i][j] − x[i+1][j+1] + 0.5).
        let x = [5., 2., 3., 4., 1., 6., 7., 0., 8.];
        assert_eq!(t.forward(&x, 1), vec![4.5, 0.0, 4.5, 0.0]);

        let mut t = torso((1, 4, 4), &[spec(1, 2, 2)], 0);
        t.layers[0].w = vec![1.0, 1.0, 1.0, 1.0];
        t.layers[0].b = vec![0.0];
        let x: Vec<f32> = (0..16).map(|v| v as f32).collect();
        // Sums of the four 2×2 blocks of [[0 1 2 3] [4 5 6 7] [8 9 10 11] [12 13 14 15]].
        assert_eq!(t.forward(&x, 1), vec![10.0, 18.0, 42.0, 50.0]);
    }

    /// Two channels in, two layers, a batch of 2: the hand-written backward pass equals
    /// one-sided finite differences of `L = Σ r ⊙ features` for every weight and bias.
    #[test]
    fn backward_matches_finite_differences() {
        let specs = [spec(3, 3, 2), spec(2, 2, 1)];
        let base = torso((2, 7, 7), &specs, 3);
        let n = 2;
        let x: Vec<f32> = (0..n * 98).map(|i| ((i as f32) * 0.61).sin()).collect();
        let feats = base.features();
        let r: Vec<f32> = (0..n * feats).map(|i| ((i as f32) * 1.3).cos()).collect();
        let loss = |t: &Torso| -> f64 {
            let f = t.forward(&x, n);
            f.iter().zip(&r).map(|(a, b)| f64::from(a * b)).sum()
        };
        let (_, tape) = base.forward_taped(&x, n);
        let grads = base.backward(&tape, &r);
        let h = 1e-2f32;
        let mut worst = 0.0f64;
        for (li, layer_grads) in grads.iter().enumerate() {
            for which in 0..2 {
                let len = [base.layers[li].w.len(), base.layers[li].b.len()][which];
                for j in 0..len {
                    let at = |delta: f32| {
                        let mut t = base.clone();
                        let p = if which == 0 {
                            &mut t.layers[li].w
                        } else {
                            &mut t.layers[li].b
                        };
                        p[j] += delta;
                        loss(&t)
                    };
                    // The loss is piecewise linear in each parameter (ReLU kinks): the
                    // gradient must equal the slope on at least one side of the point.
                    let (up, centre, down) = (at(h), at(0.0), at(-h));
                    let analytic = f64::from([&layer_grads.0, &layer_grads.1][which][j]);
                    let err = ((up - centre) / f64::from(h) - analytic)
                        .abs()
                        .min(((centre - down) / f64::from(h) - analytic).abs());
                    worst = worst.max(err);
                }
            }
        }
        assert!(worst < 2e-3, "largest gradient error {worst}");
    }
}
