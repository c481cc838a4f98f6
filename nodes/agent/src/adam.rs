//! Adam (Kingma & Ba 2015) over a stack's flat parameter buffer, one
//! member (one seed's team) at a time.
//!
//! Adam is elementwise: every parameter's step depends only on its own
//! gradient history. Run over a member's parameters it is exactly one Adam
//! per agent, as long as the gradients of agent `i`'s slice come from agent
//! `i`'s loss alone (the learner sums the agents' losses, so they do) and
//! nothing couples the elements (no global gradient-norm clipping, no
//! weight decay across agents). Each member keeps its own step count and
//! learning rate (the learner holds them), because members of a stack take
//! their gradient steps on their own schedules.
//!
//! The update is PyTorch's `torch.optim.Adam` with its defaults (betas 0.9
//! and 0.999, eps 1e-8, no weight decay, no amsgrad), written as a plain
//! loop in float32: the same operations in the same order as libtorch's
//! kernels, with no fused multiply-add, so the bits depend on neither the
//! CPU nor where a member sits in the stack. [`AdamForm::Keras`] is the same
//! loop with other scalars: the bias correction of `v` moved into the step
//! size, and Keras' 1e-7 added to the uncorrected `sqrt(v)`.

use std::ops::Range;

use crate::AdamForm;

/// First-moment decay, PyTorch's default.
pub const BETA1: f64 = 0.9;
/// Second-moment decay, PyTorch's default.
pub const BETA2: f64 = 0.999;
/// Denominator term, PyTorch's default.
pub const EPS: f64 = 1e-8;
/// Denominator term, Keras' default (`tf.keras.optimizers.Adam`).
pub const KERAS_EPS: f64 = 1e-7;

/// One step's scalars, as libtorch casts them for a float tensor.
#[derive(Clone, Copy)]
struct Scalars {
    lerp_weight: f32,
    beta2: f32,
    one_minus_beta2: f32,
    bias2: f32,
    eps: f32,
    step_size: f32,
}

impl Scalars {
    /// The scalars of step number `step` (1-based) at `learning_rate`.
    fn of(step: u64, learning_rate: f64, form: AdamForm) -> Self {
        let t = i32::try_from(step).unwrap_or(i32::MAX);
        let bias1 = 1.0 - BETA1.powi(t);
        let bias2 = 1.0 - BETA2.powi(t);
        let (bias2_in_denominator, eps, step_size) = match form {
            AdamForm::Pytorch => (bias2, EPS, -learning_rate / bias1),
            // Dividing v by exactly 1 leaves it as it is, so the loop below is Keras'
            // `sqrt(v) + eps` with `lr * sqrt(1 - b2^t) / (1 - b1^t)` as the step size.
            AdamForm::Keras => (1.0, KERAS_EPS, -learning_rate * bias2.sqrt() / bias1),
        };
        Self {
            lerp_weight: (1.0 - BETA1) as f32,
            beta2: BETA2 as f32,
            one_minus_beta2: (1.0 - BETA2) as f32,
            bias2: bias2_in_denominator as f32,
            eps: eps as f32,
            step_size: step_size as f32,
        }
    }
}

/// The elementwise step. Every operation is IEEE-rounded (no fused
/// multiply-add; sqrt and division are exact-rounded at any vector width),
/// so the AVX2 build and the baseline one give the same bits.
#[inline(always)]
fn update(p: &mut [f32], m: &mut [f32], v: &mut [f32], grads: &[f32], s: Scalars) {
    for (((p, m), v), &g) in p.iter_mut().zip(m).zip(v).zip(grads) {
        // m = lerp(m, g, 1 - b1); v = b2 v + g (g (1 - b2))
        *m += s.lerp_weight * (g - *m);
        *v = *v * s.beta2 + g * (g * s.one_minus_beta2);
        // p += (m * -lr / bias1) / (sqrt(v / bias2) + eps)
        let denom = (*v / s.bias2).sqrt() + s.eps;
        *p += (*m * s.step_size) / denom;
    }
}

/// Adam's moments for one flat parameter buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct FlatAdam {
    /// First moments, one per parameter.
    exp_avg: Vec<f32>,
    /// Second moments, one per parameter.
    exp_avg_sq: Vec<f32>,
    /// Which Adam.
    form: AdamForm,
}

impl FlatAdam {
    /// Zero moments for `numel` parameters, stepped as `form` steps them.
    pub fn new(numel: usize, form: AdamForm) -> Self {
        Self {
            exp_avg: vec![0.0; numel],
            exp_avg_sq: vec![0.0; numel],
            form,
        }
    }

    /// Step number `step` (1-based) of one member: the parameters
    /// `params[r]` for each `r` of `ranges`, with gradients `grads[r]`. The
    /// step's scalars (two powers) are worked out once for all the ranges.
    pub fn step_ranges(
        &mut self,
        params: &mut [f32],
        grads: &[f32],
        ranges: &[Range<usize>],
        step: u64,
        learning_rate: f64,
    ) {
        let scalars = Scalars::of(step, learning_rate, self.form);
        for range in ranges {
            let p = &mut params[range.clone()];
            let m = &mut self.exp_avg[range.clone()];
            let v = &mut self.exp_avg_sq[range.clone()];
            let g = &grads[range.clone()];
            #[cfg(target_arch = "x86_64")]
            if crate::cpu::simd_level() == crate::cpu::SimdLevel::Avx2 {
                #[target_feature(enable = "avx2")]
                fn avx2(p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32], s: Scalars) {
                    update(p, m, v, g, s);
                }
                // SAFETY: simd_level() reports AVX2 only where the CPU has it.
                #[allow(unsafe_code)]
                unsafe {
                    avx2(p, m, v, g, scalars)
                };
                continue;
            }
            update(p, m, v, g, scalars);
        }
    }

    /// The moments `(m, v)` of the whole buffer.
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.exp_avg, &self.exp_avg_sq)
    }

    /// The moments of `range`, for a member's checkpoint.
    pub fn moments_of(&self, range: Range<usize>) -> (&[f32], &[f32]) {
        (&self.exp_avg[range.clone()], &self.exp_avg_sq[range])
    }

    /// Puts back the moments of `range` (slices of its length).
    pub fn restore(&mut self, range: Range<usize>, m: &[f32], v: &[f32]) {
        self.exp_avg[range.clone()].copy_from_slice(m);
        self.exp_avg_sq[range].copy_from_slice(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, OptimizerConfig};
    use tch::{Device, Kind, Tensor};

    #[test]
    fn matches_libtorch_adam() {
        tch::manual_seed(11);
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().randn("w", &[50], 0.0, 1.0);
        let mut theirs = nn::Adam::default().build(&vs, 3e-3).expect("adam");
        let mut ours_params = Vec::<f32>::try_from(&w.detach()).expect("w");
        let mut ours = FlatAdam::new(50, AdamForm::Pytorch);
        let target = Tensor::randn([50], (Kind::Float, Device::Cpu));
        let target_values = Vec::<f32>::try_from(&target).expect("target");
        for step in 1..=20 {
            let loss = (&w - &target).square().sum(Kind::Float);
            theirs.backward_step(&loss);
            let grads: Vec<f32> = ours_params
                .iter()
                .zip(&target_values)
                .map(|(p, t)| (p - t) * 2.0)
                .collect();
            ours.step_ranges(
                &mut ours_params,
                &grads,
                std::slice::from_ref(&(0..50)),
                step,
                3e-3,
            );
        }
        let theirs_values = Vec::<f32>::try_from(&w.detach()).expect("w");
        for (a, b) in ours_params.iter().zip(&theirs_values) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn a_step_touches_its_ranges_only() {
        let mut params = vec![1.0f32; 12];
        let mut adam = FlatAdam::new(12, AdamForm::Pytorch);
        adam.step_ranges(&mut params, &[0.5; 12], &[3..5, 7..9], 1, 0.1);
        let stepped = |i: usize| (3..5).contains(&i) || (7..9).contains(&i);
        for (i, &p) in params.iter().enumerate() {
            assert_eq!(p < 1.0, stepped(i), "parameter {i}: {p}");
        }
        let (m, v) = adam.moments();
        for i in (0..12).filter(|&i| !stepped(i)) {
            assert_eq!((m[i], v[i]), (0.0, 0.0), "moments of parameter {i}");
        }
    }

    #[test]
    fn the_keras_form_puts_its_term_on_the_uncorrected_root() {
        // Step 1 from zero moments: m = 0.1 g, v = 0.001 g^2; Keras moves the
        // parameter by lr sqrt(0.001) / 0.1 * m / (sqrt(v) + 1e-7), PyTorch by
        // lr / 0.1 * m / (sqrt(v / 0.001) + 1e-8).
        let (lr, g) = (1e-3, 1e-5f32);
        let step = |form| {
            let mut p = vec![0.0f32];
            FlatAdam::new(1, form).step_ranges(&mut p, &[g], std::slice::from_ref(&(0..1)), 1, lr);
            f64::from(-p[0])
        };
        let g = f64::from(g);
        let (m, v) = (0.1 * g, 0.001 * g * g);
        let keras = lr * 0.001f64.sqrt() / 0.1 * m / (v.sqrt() + 1e-7);
        let pytorch = lr / 0.1 * m / ((v / 0.001).sqrt() + 1e-8);
        assert!(
            (step(AdamForm::Keras) / keras - 1.0).abs() < 1e-5,
            "{}",
            step(AdamForm::Keras)
        );
        assert!((step(AdamForm::Pytorch) / pytorch - 1.0).abs() < 1e-5);
        // With a gradient this small the terms matter: Keras' step is a quarter shorter.
        assert!(keras < 0.8 * pytorch, "{keras} vs {pytorch}");
    }
}
