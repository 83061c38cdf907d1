//! A plain-Rust copy of an [`super::Network`] for greedy inference one observation at a time
//! (evaluation steps an environment thousands of times; a tensor per step would dominate).

use crate::policy::Policy;

/// Weights `(W: in×out row-major, b)` per layer, ReLU between layers.
#[derive(Debug, Clone)]
pub struct InferenceMlp {
    layers: Vec<(Vec<f32>, Vec<f32>)>,
    sizes: Vec<usize>,
    buf: (Vec<f32>, Vec<f32>),
}

impl InferenceMlp {
    pub(crate) fn new(layers: Vec<(Vec<f32>, Vec<f32>)>, sizes: Vec<usize>) -> Self {
        let widest = sizes.iter().copied().max().unwrap_or(0);
        Self {
            layers,
            sizes,
            buf: (Vec::with_capacity(widest), Vec::with_capacity(widest)),
        }
    }

    /// The logits of one observation.
    pub fn logits(&self, obs: &[f32]) -> Vec<f32> {
        let mut x = obs.to_vec();
        let mut y = Vec::new();
        self.forward_into(&mut x, &mut y);
        x
    }

    fn forward_into(&self, x: &mut Vec<f32>, y: &mut Vec<f32>) {
        assert_eq!(
            x.len(),
            self.sizes[0],
            "observation has {} values, model expects {}",
            x.len(),
            self.sizes[0]
        );
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let out = b.len();
            y.clear();
            y.extend_from_slice(b);
            for (j, &xj) in x.iter().enumerate() {
                let row = &w[j * out..(j + 1) * out];
                for (yk, &wk) in y.iter_mut().zip(row) {
                    *yk += xj * wk;
                }
            }
            if i < last {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            std::mem::swap(x, y);
        }
    }
}

impl Policy for InferenceMlp {
    fn act(&mut self, observation: &[f32]) -> u32 {
        let (mut x, mut y) = std::mem::take(&mut self.buf);
        x.clear();
        x.extend_from_slice(observation);
        self.forward_into(&mut x, &mut y);
        let action = super::argmax(&x) as u32;
        self.buf = (x, y);
        action
    }

    fn action_probs(&mut self, observation: &[f32]) -> Option<Vec<f32>> {
        Some(super::softmax_rows(
            &self.logits(observation),
            self.sizes[self.sizes.len() - 1],
        ))
    }
}
