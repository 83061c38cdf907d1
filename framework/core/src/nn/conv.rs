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
//! each layer unfolds one image at a time (`im2col`, into a buffer that stays in cache) and
//! multiplies it by the filters (the `gemm` crate, which dfdx's own matrix products use), and
//! [`Torso::backward`] back-propagates by hand from the gradient of the features, which the
//! dense head's dfdx graph provides (see [`super::Grads`]), unfolding each image again. The
//! gradient is checked against finite differences in the tests, the unfolding against its
//! definition.
//!
//! Unfolding goes through a *phase layout* of the image ([`Conv::to_phases`]: each row split
//! into its `stride` interleaved phases), in which every row of one filter tap is a
//! contiguous run: the unfolded image is built from copies of runs, and its adjoint adds runs.
//! Every value and every sum is the same, in the same order, as unfolding pixel by pixel.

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

    /// Values per row of the phase layout (see [`Conv::to_phases`]): `s` phases of
    /// `⌈w / s⌉` values.
    fn phase_row(&self) -> usize {
        let s = self.spec.stride;
        s * self.input.2.div_ceil(s)
    }

    /// Calls `f(run, src)` for every run of `ow` unfolded values, in the order of `cols`:
    /// run `run` of `cols` (`cols[run·ow..(run + 1)·ow]`) holds the values at
    /// `src..src + ow` of the image in its phase layout, i.e.
    /// `cols[(ci·k + ki)·k + kj][oy·ow + ox] = x[ci][oy·s + ki][ox·s + kj]`.
    fn for_each_run(&self, mut f: impl FnMut(usize, usize)) {
        let ((c, h, w), (_, oh, _)) = (self.input, self.output);
        let (k, s) = (self.spec.kernel, self.spec.stride);
        let (g, row) = (w.div_ceil(s), self.phase_row());
        let mut run = 0;
        for ci in 0..c {
            for ki in 0..k {
                for kj in 0..k {
                    // Tap `kj` reads pixels kj, kj + s, …: phase kj mod s from index ⌊kj / s⌋.
                    let lane = (kj % s) * g + kj / s;
                    for oy in 0..oh {
                        f(run, (ci * h + oy * s + ki) * row + lane);
                        run += 1;
                    }
                }
            }
        }
    }

    /// Image `x` in the phase layout: each row of `w` pixels split into its `s` phases,
    /// `phases[(ci·h + y)·s·g + r·g + j] = x[ci][y][j·s + r]` (`g = ⌈w / s⌉`; slots past the
    /// row's end are never read), so that every run of a filter tap is contiguous. At
    /// stride 1 this is the image itself.
    fn to_phases<'a>(&self, x: &'a [f32], phases: &'a mut Vec<f32>) -> &'a [f32] {
        let (w, s) = (self.input.2, self.spec.stride);
        if s == 1 {
            return x;
        }
        let (g, row) = (w.div_ceil(s), self.phase_row());
        phases.resize(x.len() / w * row, 0.0);
        for (pixels, out) in x.chunks_exact(w).zip(phases.chunks_exact_mut(row)) {
            match s {
                2 => split_phases::<2>(pixels, out, g),
                4 => split_phases::<4>(pixels, out, g),
                _ => {
                    for (j, group) in pixels.chunks(s).enumerate() {
                        for (r, &v) in group.iter().enumerate() {
                            out[r * g + j] = v;
                        }
                    }
                }
            }
        }
        phases
    }

    /// Unfold one image `x` into `cols` (`in·k·k` rows of `oh·ow`), see
    /// [`Conv::for_each_run`]; `phases` is scratch space.
    fn im2col(&self, x: &[f32], cols: &mut [f32], phases: &mut Vec<f32>) {
        let ow = self.output.2;
        let src = self.to_phases(x, phases);
        self.for_each_run(|run, at| {
            copy_run(&mut cols[run * ow..(run + 1) * ow], &src[at..at + ow])
        });
    }

    /// `ReLU(W·im2col(x) + b)` for a batch of `n` images, one image at a time through one
    /// unfolded image's worth of scratch space (which stays in cache).
    fn forward(&self, x: &[f32], n: usize) -> Vec<f32> {
        let (rows, p, o) = (self.patch(), self.positions(), self.spec.out_channels);
        let mut cols = vec![0.0; rows * p];
        let mut phases = Vec::new();
        // Written in full before it is read: no zeroing first.
        let mut out = Vec::with_capacity(n * o * p);
        let in_len = x.len() / n;
        for i in 0..n {
            self.im2col(&x[i * in_len..(i + 1) * in_len], &mut cols, &mut phases);
            for &b in &self.b {
                out.extend(std::iter::repeat_n(b, p));
            }
            let y = &mut out[i * o * p..(i + 1) * o * p];
            matmul(
                (o, rows, p),
                true,
                &self.w,
                [rows, 1],
                &cols,
                [p, 1],
                y,
                [p, 1],
                Caller,
            );
        }
        out.iter_mut().for_each(|v| *v = v.max(0.0));
        out
    }

    /// The adjoint of [`Conv::im2col`]: the image gradient `dx` of one image from its
    /// unfolded gradient `cols`. Every pixel sums its entries of `cols` from zero in `cols`'
    /// order (one run at a time, so the runs of one pixel in the order of their taps); at
    /// stride > 1 in the phase layout (`phases`, scratch), then written back to `dx`.
    fn col2im(&self, cols: &[f32], dx: &mut [f32], phases: &mut Vec<f32>) {
        let (w, s, ow) = (self.input.2, self.spec.stride, self.output.2);
        let acc: &mut [f32] = if s == 1 {
            dx.fill(0.0);
            dx
        } else {
            phases.clear();
            phases.resize(dx.len() / w * self.phase_row(), 0.0);
            phases
        };
        self.for_each_run(|run, at| {
            let from = &cols[run * ow..(run + 1) * ow];
            for (d, &c) in acc[at..at + ow].iter_mut().zip(from) {
                *d += c;
            }
        });
        if s > 1 {
            let (g, row) = (w.div_ceil(s), self.phase_row());
            for (pixels, sums) in dx.chunks_exact_mut(w).zip(phases.chunks_exact(row)) {
                match s {
                    2 => join_phases::<2>(sums, pixels, g),
                    4 => join_phases::<4>(sums, pixels, g),
                    _ => {
                        for (j, group) in pixels.chunks_mut(s).enumerate() {
                            for (r, v) in group.iter_mut().enumerate() {
                                *v = sums[r * g + j];
                            }
                        }
                    }
                }
            }
        }
    }
}

/// One row of [`Conv::to_phases`] at stride `S`: `out[r·g + j] = pixels[j·S + r]`.
fn split_phases<const S: usize>(pixels: &[f32], out: &mut [f32], g: usize) {
    let mut lanes = out.chunks_exact_mut(g);
    let mut lanes: [&mut [f32]; S] = std::array::from_fn(|_| lanes.next().expect("S phases"));
    let mut groups = pixels.chunks_exact(S);
    for (j, group) in (&mut groups).enumerate() {
        for (lane, &v) in lanes.iter_mut().zip(group) {
            lane[j] = v;
        }
    }
    let j = pixels.len() / S;
    for (lane, &v) in lanes.iter_mut().zip(groups.remainder()) {
        lane[j] = v;
    }
}

/// The inverse of [`split_phases`]: `pixels[j·S + r] = phases[r·g + j]`.
fn join_phases<const S: usize>(phases: &[f32], pixels: &mut [f32], g: usize) {
    let mut lanes = phases.chunks_exact(g);
    let lanes: [&[f32]; S] = std::array::from_fn(|_| lanes.next().expect("S phases"));
    let j_end = pixels.len() / S;
    let (full, rest) = pixels.split_at_mut(j_end * S);
    for (j, group) in full.chunks_exact_mut(S).enumerate() {
        for (v, lane) in group.iter_mut().zip(&lanes) {
            *v = lane[j];
        }
    }
    for (v, lane) in rest.iter_mut().zip(&lanes) {
        *v = lane[j_end];
    }
}

/// `dst.copy_from_slice(src)` in copies of a constant size (eight values, the last one
/// overlapping its predecessor; four for shorter runs): the runs are a few values long, and
/// `copy_from_slice` would call `memcpy` for each of them.
#[inline(always)]
fn copy_run(dst: &mut [f32], src: &[f32]) {
    fn copy<const N: usize>(dst: &mut [f32], src: &[f32], at: usize) {
        let d: &mut [f32; N] = (&mut dst[at..at + N]).try_into().expect("N values");
        let s: &[f32; N] = src[at..at + N].try_into().expect("N values");
        *d = *s;
    }
    let n = dst.len();
    assert_eq!(n, src.len());
    if n >= 8 {
        for at in (0..n - 7).step_by(8) {
            copy::<8>(dst, src, at);
        }
        if !n.is_multiple_of(8) {
            copy::<8>(dst, src, n - 8);
        }
    } else if n >= 4 {
        copy::<4>(dst, src, 0);
        copy::<4>(dst, src, n - 4);
    } else {
        for (d, &v) in dst.iter_mut().zip(src) {
            *d = v;
        }
    }
}

/// `db[f] += Σ_j dz[f][j]` for every filter `f` (rows of `p` values of `dz`), each row summed
/// in order from −0.0 as `Iterator::sum` does; eight rows at a time, so the additions of
/// different rows overlap.
fn add_row_sums(db: &mut [f32], dz: &[f32], p: usize) {
    for (db, rows) in db.chunks_mut(8).zip(dz.chunks(8 * p)) {
        let mut acc = [-0.0f32; 8];
        for j in 0..p {
            for (a, row) in acc.iter_mut().zip(rows.chunks_exact(p)) {
                *a += row[j];
            }
        }
        for (g, a) in db.iter_mut().zip(acc) {
            *g += a;
        }
    }
}

/// A stack of convolutions on images of one shape.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Torso {
    pub(crate) layers: Vec<Conv>,
}

/// What a recorded forward pass keeps for [`Torso::backward`]: the batch of images and every
/// layer's (post-ReLU) output. The backward pass unfolds each layer's input again, image by
/// image, rather than keeping the unfolded batch (`in·k²` times larger than the input, it
/// would not stay in cache).
pub(crate) struct TorsoTape {
    n: usize,
    input: Vec<f32>,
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
            input: x.to_vec(),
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
            let out = layer.forward(input, n);
            match tape.as_deref_mut() {
                Some(t) => t.outputs.push(out),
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
            // (A select and an unconditional store, which vectorise.)
            for (d, &y) in d_out.iter_mut().zip(&tape.outputs[li]) {
                *d = if y <= 0.0 { 0.0 } else { *d };
            }
            let (dw, db) = &mut grads[li];
            let mut d_in = if li > 0 {
                vec![0.0f32; n * layer.input.0 * layer.input.1 * layer.input.2]
            } else {
                Vec::new()
            };
            let input: &[f32] = if li == 0 {
                &tape.input
            } else {
                &tape.outputs[li - 1]
            };
            let in_len = input.len() / n;
            let mut cols = vec![0.0f32; rows * p];
            let mut dw_t = vec![0.0f32; rows * o];
            let mut d_cols = vec![0.0f32; rows * p];
            let mut phases = Vec::new();
            for i in 0..n {
                let dz = &d_out[i * o * p..(i + 1) * o * p];
                layer.im2col(&input[i * in_len..(i + 1) * in_len], &mut cols, &mut phases);
                add_row_sums(db, dz, p);
                // dW (o × rows) += dZ (o × p) · colsᵀ (p × rows), into dW's transpose: written
                // column by column, gemm reads `cols` where it lies instead of packing it.
                matmul(
                    (o, p, rows),
                    true,
                    dz,
                    [p, 1],
                    &cols,
                    [1, p],
                    &mut dw_t,
                    [1, o],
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
                    let dx = &mut d_in[i * in_len..(i + 1) * in_len];
                    layer.col2im(&d_cols, dx, &mut phases);
                }
            }
            for (r, column) in dw_t.chunks_exact(o).enumerate() {
                for (i, &v) in column.iter().enumerate() {
                    dw[i * rows + r] = v;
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

    /// `im2col` puts every pixel where the definition says, and `col2im` sums each pixel's
    /// entries in `cols`' order, bit for bit, on shapes that take every path: strides 1–5
    /// (2 and 4 have their own phase splitting), runs shorter than 4, of 4–7 and of 8 or
    /// more values, widths that strides do not divide, pixels no filter reaches.
    #[test]
    fn unfolding_and_its_adjoint_match_their_definitions() {
        use rand::Rng;
        let mut rng = crate::rng::derived_rng(11, &["unfold"]);
        // (channels, height, width, kernel, stride)
        for (c, h, w, k, s) in [
            (2, 9, 9, 3, 1),
            (3, 5, 4, 2, 1),
            (2, 20, 20, 4, 2),
            (1, 7, 11, 3, 2),
            (4, 84, 84, 8, 4),
            (2, 13, 19, 5, 4),
            (2, 17, 16, 3, 3),
            (1, 12, 29, 4, 5),
        ] {
            let layer = &torso((c, h, w), &[spec(2, k, s)], 0).layers[0];
            let (oh, ow) = (layer.output.1, layer.output.2);
            let (rows, p) = (layer.patch(), layer.positions());
            let x: Vec<f32> = (0..c * h * w).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut cols = vec![f32::NAN; rows * p];
            let mut phases = Vec::new();
            layer.im2col(&x, &mut cols, &mut phases);
            let g: Vec<f32> = (0..rows * p).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut expected_dx = vec![0.0f32; c * h * w];
            for ci in 0..c {
                for ki in 0..k {
                    for kj in 0..k {
                        for oy in 0..oh {
                            for ox in 0..ow {
                                let r = (ci * k + ki) * k + kj;
                                let pixel = (ci * h + oy * s + ki) * w + ox * s + kj;
                                let at = r * p + oy * ow + ox;
                                assert_eq!(
                                    cols[at].to_bits(),
                                    x[pixel].to_bits(),
                                    "{c}x{h}x{w} k{k} s{s}"
                                );
                                expected_dx[pixel] += g[at];
                            }
                        }
                    }
                }
            }
            let mut dx = vec![f32::NAN; c * h * w];
            layer.col2im(&g, &mut dx, &mut phases);
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&dx),
                bits(&expected_dx),
                "col2im {c}x{h}x{w} k{k} s{s}"
            );
        }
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
