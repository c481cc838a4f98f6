//! Adam (Kingma & Ba 2015) over a team's flat parameter buffer.
//!
//! Adam is elementwise: every parameter's step depends only on its own
//! gradient history. Run over the team's stacked parameters it is exactly
//! one Adam per agent, as long as the gradients of agent `i`'s slice come
//! from agent `i`'s loss alone (the learner sums the agents' losses, so
//! they do) and nothing couples the elements (no global gradient-norm
//! clipping, no weight decay across agents). The step counter is shared
//! because every agent steps at the same time. Keeping the moments as
//! plain tensors, rather than inside libtorch's optimiser, is what lets a
//! checkpoint save and restore them.
//!
//! The update is PyTorch's `torch.optim.Adam` with its defaults
//! (betas 0.9 and 0.999, eps 1e-8, no weight decay, no amsgrad).

use tch::{Kind, Tensor};

/// First-moment decay, PyTorch's default.
pub const BETA1: f64 = 0.9;
/// Second-moment decay, PyTorch's default.
pub const BETA2: f64 = 0.999;
/// Denominator term, PyTorch's default.
pub const EPS: f64 = 1e-8;

/// Adam state for one flat parameter buffer.
#[derive(Debug)]
pub struct FlatAdam {
    learning_rate: f64,
    steps: u64,
    /// First moments, one per parameter.
    exp_avg: Tensor,
    /// Second moments, one per parameter.
    exp_avg_sq: Tensor,
}

impl FlatAdam {
    /// Fresh state for `numel` parameters.
    pub fn new(numel: i64, learning_rate: f64) -> Self {
        let zeros = || Tensor::zeros([numel], (Kind::Float, tch::Device::Cpu));
        Self {
            learning_rate,
            steps: 0,
            exp_avg: zeros(),
            exp_avg_sq: zeros(),
        }
    }

    /// One step: `params -= lr * m_hat / (sqrt(v_hat) + eps)`, in place.
    pub fn step(&mut self, params: &mut Tensor, grads: &Tensor) {
        tch::no_grad(|| {
            self.steps += 1;
            let t = self.steps as i32;
            let bias1 = 1.0 - BETA1.powi(t);
            let bias2 = 1.0 - BETA2.powi(t);
            // m = b1 m + (1 - b1) g;  v = b2 v + (1 - b2) g^2
            let _ = self.exp_avg.lerp_(grads, 1.0 - BETA1);
            let _ = self.exp_avg_sq.g_mul_scalar_(BETA2);
            let _ = self.exp_avg_sq.addcmul_(grads, &(grads * (1.0 - BETA2)));
            // p -= (lr / bias1) m / (sqrt(v) / sqrt(bias2) + eps)
            let mut denom = &self.exp_avg_sq / bias2;
            let _ = denom.sqrt_().g_add_scalar_(EPS);
            let _ = params.addcdiv_(&(&self.exp_avg * (-self.learning_rate / bias1)), &denom);
        });
    }

    /// Changes the learning rate of the following steps.
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.learning_rate = learning_rate;
    }

    /// The current learning rate.
    pub fn learning_rate(&self) -> f64 {
        self.learning_rate
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The moments `(m, v)`, for a checkpoint.
    pub fn moments(&self) -> (&Tensor, &Tensor) {
        (&self.exp_avg, &self.exp_avg_sq)
    }

    /// Restores the state a checkpoint saved; `m` and `v` must have the
    /// buffer's length.
    pub fn restore(&mut self, steps: u64, m: &[f32], v: &[f32]) {
        self.steps = steps;
        tch::no_grad(|| {
            self.exp_avg.copy_(&Tensor::from_slice(m));
            self.exp_avg_sq.copy_(&Tensor::from_slice(v));
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn::{self, OptimizerConfig};
    use tch::Device;

    #[test]
    fn matches_libtorch_adam() {
        tch::manual_seed(11);
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().randn("w", &[50], 0.0, 1.0);
        let mut theirs = nn::Adam::default().build(&vs, 3e-3).expect("adam");
        let mut ours_params = w.detach().copy();
        let mut ours = FlatAdam::new(50, 3e-3);
        let target = Tensor::randn([50], (Kind::Float, Device::Cpu));
        for _ in 0..20 {
            let loss = (&w - &target).square().sum(Kind::Float);
            theirs.backward_step(&loss);
            let grads = tch::no_grad(|| (&ours_params - &target) * 2.0);
            ours.step(&mut ours_params, &grads);
        }
        let diff = (&ours_params - &w).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "max difference {diff}");
        assert_eq!(ours.steps(), 20);
    }
}
