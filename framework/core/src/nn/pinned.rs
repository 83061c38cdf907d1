//! The single-network training path pinned to the exact floats of the code before multi-head
//! networks, summed losses and multi-set Adam were added (captured at commit `19a58c0`):
//! a few steps of BC-like training (CE with dropout, GCE, CE plus USN's negative term, the
//! DQN's TD loss) of the paper's 3 × 32 MLP, and CE steps of a small convolutional network.
//! Any change of the arithmetic of `Network::forward_taped`, `Network::logits`, `LossGraph`,
//! `td_huber_loss` or `Adam::step` on one network shows here as a changed bit.
//!
//! These pins are of native arithmetic (`Arithmetic::Native`): the values depend on the CPU's
//! SIMD path through `gemm` (captured on x86-64 with AVX-512; they also hold on AVX2); another
//! instruction set may round differently. Portable arithmetic, the default, gives the same bits
//! on every kernel, and those bits are pinned too
//! (`portable_training_steps_are_the_same_on_every_kernel`).

use super::PositiveKind;
use super::{td_huber_loss, Adam, AdamConfig, LossGraph, Network};
use super::{with_arithmetic, with_subnormals_flushed, Arithmetic};
use rand::Rng;

/// FNV-1a over the bits of every parameter, in `named_parameters` order.
fn parameter_hash(net: &Network) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (_, _, values) in net.named_parameters() {
        for v in values {
            for byte in v.to_bits().to_le_bytes() {
                h ^= u64::from(byte);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

/// Runs the MLP steps; returns each step's loss bits, the parameter hash, the first three
/// values of the first weight and the greedy logits of one state (bits).
fn mlp_run() -> (Vec<u64>, u64, Vec<u32>, Vec<u32>) {
    let mut net = Network::new(&[8, 32, 32, 32, 4], 0.2, 11);
    let mut adam = Adam::new(
        &net,
        AdamConfig {
            lr: 3e-3,
            ..AdamConfig::default()
        },
    );
    let mut rng = crate::rng::derived_rng(3, &["pinned"]);
    let b = 16;
    let mut losses = Vec::new();
    for step in 0..6 {
        let states: Vec<f32> = (0..b * 8).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let labels: Vec<u32> = (0..b).map(|_| rng.gen_range(0..4)).collect();
        let logits = net.forward_taped(&states, b, step % 2 == 0);
        let loss = match step {
            0 | 1 => LossGraph::new(logits, &labels, PositiveKind::Ce).finish(None),
            2 => LossGraph::new(logits, &labels, PositiveKind::Gce { q: 0.7 }).finish(None),
            3 | 4 => {
                let graph = LossGraph::new(logits, &labels, PositiveKind::Ce);
                // Soft negative targets on every other sample, uniform over the other actions.
                let mut targets = vec![0.0f32; b * 4];
                for i in (0..b).step_by(2) {
                    for k in 0..4 {
                        if k != labels[i] as usize {
                            targets[i * 4 + k] = 1.0 / 3.0;
                        }
                    }
                }
                graph.finish(Some((&targets, 0.5)))
            }
            _ => {
                let targets: Vec<f32> = (0..b).map(|_| rng.gen_range(-2.0..2.0)).collect();
                td_huber_loss(logits, &labels, &targets)
            }
        };
        losses.push(loss.value().to_bits());
        adam.step(&mut net, &loss.backward());
    }
    let first: Vec<u32> = net.named_parameters()[0].2[..3]
        .iter()
        .map(|v| v.to_bits())
        .collect();
    let state = [0.1f32, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, -0.8];
    let logits = net
        .logits(&state, 1, false)
        .iter()
        .map(|v| v.to_bits())
        .collect();
    (losses, parameter_hash(&net), first, logits)
}

/// Runs three CE steps of a small torso network; returns the loss bits and parameter hash.
fn cnn_run() -> (Vec<u64>, u64) {
    let mut rng = crate::rng::derived_rng(5, &["pinned-cnn"]);
    let pixel = |rng: &mut _| Rng::gen_range(rng, 0.0..1.0);
    ce_steps(&super::testutil::small_cnn(), 4, 4, 3, &mut rng, pixel)
}

/// `steps` CE steps (no dropout) of the network of `arch` built with seed `seed`, each on a
/// fresh batch of `b` inputs drawn value by value by `value`, then labels, from `rng`; the
/// loss bits of every step and the parameter hash after the last.
fn ce_steps<R: Rng>(
    arch: &super::Architecture,
    seed: u64,
    b: usize,
    steps: usize,
    rng: &mut R,
    value: impl Fn(&mut R) -> f32,
) -> (Vec<u64>, u64) {
    let mut net = Network::build(arch, seed).unwrap();
    let mut adam = Adam::new(&net, AdamConfig::default());
    let mut losses = Vec::new();
    for _ in 0..steps {
        let states: Vec<f32> = (0..b * net.input_dim()).map(|_| value(rng)).collect();
        let labels: Vec<u32> = (0..b)
            .map(|_| rng.gen_range(0..arch.outputs as u32))
            .collect();
        let loss = LossGraph::new(
            net.forward_taped(&states, b, false),
            &labels,
            PositiveKind::Ce,
        )
        .finish(None);
        losses.push(loss.value().to_bits());
        adam.step(&mut net, &loss.backward());
    }
    (losses, parameter_hash(&net))
}

/// Captured from the code at commit `19a58c0` (before multi-head networks).
#[test]
fn bc_training_steps_are_bit_identical_to_the_captured_ones() {
    let native = |f: &dyn Fn() -> _| with_arithmetic(Arithmetic::Native, f);
    let (losses, hash, first, logits) = native(&mlp_run);
    assert_eq!(
        losses,
        [
            0x3ff6_5725_de00_0000,
            0x3ff5_aebf_9c00_0000,
            0x3fec_38a8_f800_0000,
            0x3ff7_2c67_7f89_ba72,
            0x3ff7_1b23_9ed5_2d7f,
            0x3fe7_655f_043c_4dd9,
        ],
        "MLP loss values"
    );
    assert_eq!(
        hash, 0x8607_43ba_e0ce_242d,
        "MLP parameters after six steps"
    );
    assert_eq!(
        first,
        [0xbe6a_3465, 0x3ba7_5473, 0xbe8d_5dc9],
        "first weights"
    );
    assert_eq!(
        logits,
        [0x3e32_c0a7, 0x3d6a_9868, 0x3e3b_ec07, 0xbd98_0381],
        "greedy logits"
    );
    let (losses, hash) = with_arithmetic(Arithmetic::Native, cnn_run);
    assert_eq!(
        losses,
        [
            0x3ff1_46c0_0800_0000,
            0x3ff1_b0ec_9800_0000,
            0x3ff2_52d7_1000_0000,
        ],
        "CNN loss values"
    );
    assert_eq!(
        hash, 0x58e0_ea95_6f76_02a2,
        "CNN parameters after three steps"
    );
}

/// Two CE steps of the Nature-DQN torso on Atari-sized frames (batch 3): the torso's real
/// product shapes (`gemm` takes other paths for them than for [`cnn_run`]'s small ones).
fn nature_cnn_run() -> (Vec<u64>, u64) {
    let arch = super::Architecture {
        input_shape: vec![4, 84, 84],
        conv: super::NATURE_CNN.to_vec(),
        hidden: vec![16],
        outputs: 6,
        dropout: 0.0,
    };
    let mut rng = crate::rng::derived_rng(6, &["pinned-nature-cnn"]);
    let frame = |rng: &mut _| f32::from(Rng::gen_range(rng, 0u8..=255)) / 255.0;
    ce_steps(&arch, 9, 3, 2, &mut rng, frame)
}

/// Captured from the code at commit `34d5963` (per-image products, im2col by rows).
#[test]
fn nature_cnn_training_steps_are_bit_identical_to_the_captured_ones() {
    let (losses, hash) = with_arithmetic(Arithmetic::Native, nature_cnn_run);
    assert_eq!(
        losses,
        [0x3ffb_d8a9_4341_a9f0, 0x3ffc_5da9_a384_2a20],
        "Nature-CNN loss values"
    );
    assert_eq!(
        hash, 0x94cd_5e02_a787_7a35,
        "Nature-CNN parameters after two steps"
    );
}

/// Portable arithmetic (`nn::Arithmetic::Portable`) gives the same bits on every kernel this
/// CPU offers, the scalar reference included: the MLP steps (dropout, CE, GCE, USN's negative
/// term, the TD loss, Adam, greedy logits), the small CNN's and the Nature-CNN torso's, with
/// subnormals flushed as `usn run` trains. So on a CPU with other vector widths (AVX-512,
/// NEON, none) training gives these bits too.
#[test]
fn portable_training_steps_are_the_same_on_every_kernel() {
    use super::portable::{force_kernel, Kernel};
    let run = |kernel: Kernel| {
        force_kernel(Some(kernel));
        let out = with_arithmetic(Arithmetic::Portable, || {
            with_subnormals_flushed(|| (mlp_run(), cnn_run(), nature_cnn_run()))
        });
        force_kernel(None);
        out
    };
    let kernels = Kernel::available();
    assert!(
        kernels.len() >= 2 || !cfg!(target_arch = "x86_64"),
        "{kernels:?}"
    );
    let reference = run(Kernel::Scalar);
    for &kernel in &kernels[1..] {
        assert_eq!(
            run(kernel),
            reference,
            "{kernel:?} against the scalar kernel"
        );
    }
    // Not native arithmetic under another name: the portable MLP run rounds otherwise.
    let native = with_arithmetic(Arithmetic::Native, || with_subnormals_flushed(mlp_run));
    assert_ne!(native, reference.0, "portable = native");
    // The bits themselves, which every CPU must give (captured on x86-64 AVX2 and the scalar
    // kernel; an AVX-512, NEON or FMA-less machine running this test checks them there).
    let digest = |x: &dyn std::fmt::Debug| {
        let text = format!("{x:?}");
        text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
    };
    assert_eq!(
        format!("{:016x}", digest(&reference)),
        "2e59650971b0f628",
        "the portable steps' bits on {:?}",
        Kernel::selected()
    );
}
