//! The agent's Q-network: an MLP from the 9-element state to one Q-value per
//! push region, with an optional dueling head.

use tch::nn::{self, Module};
use tch::Tensor;

use crate::DqnConfig;

/// Length of the state vector: 8 obstacle segments and the heading.
pub const STATE_DIM: i64 = 9;
/// Number of actions: the six push regions.
pub const NUM_ACTIONS: i64 = 6;

/// One agent's Q-network. Its variables live under the path it was built on,
/// so each agent's weights stay separate in a checkpoint.
#[derive(Debug)]
pub struct QNetwork {
    trunk: nn::Sequential,
    advantage: nn::Linear,
    value: Option<nn::Linear>,
}

impl QNetwork {
    /// Builds the network's variables under `path`.
    pub fn new(path: &nn::Path, config: &DqnConfig) -> Self {
        let mut trunk = nn::seq();
        let mut width = STATE_DIM;
        for (layer, &hidden) in config.hidden_sizes.iter().enumerate() {
            trunk = trunk
                .add(nn::linear(
                    path / format!("hidden{layer}"),
                    width,
                    hidden,
                    Default::default(),
                ))
                .add_fn(|x| x.relu());
            width = hidden;
        }
        let advantage = nn::linear(path / "advantage", width, NUM_ACTIONS, Default::default());
        let value = config
            .dueling
            .then(|| nn::linear(path / "value", width, 1, Default::default()));
        Self {
            trunk,
            advantage,
            value,
        }
    }

    /// Q-values, shape `[batch, 6]`, for states of shape `[batch, 9]`.
    pub fn q_values(&self, states: &Tensor) -> Tensor {
        let features = self.trunk.forward(states);
        let advantage = self.advantage.forward(&features);
        match &self.value {
            // Subtracting the mean advantage makes V identifiable (Wang et al. 2016).
            Some(value) => {
                value.forward(&features) + &advantage
                    - advantage.mean_dim(-1, true, tch::Kind::Float)
            }
            None => advantage,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{nn::OptimizerConfig, Device, Kind};

    fn config(dueling: bool) -> DqnConfig {
        DqnConfig {
            hidden_sizes: vec![16, 8],
            dueling,
            learning_rate: 1e-2,
            gamma: 0.9,
            huber_delta: 1.0,
            epsilon_start: 1.0,
            epsilon_end: 0.1,
            epsilon_decay_episodes: 10,
            replay_capacity: 100,
            batch_size: 4,
            learning_starts: 4,
            train_every_steps: 1,
            target_update_steps: 10,
        }
    }

    #[test]
    fn outputs_one_q_value_per_region() {
        for dueling in [false, true] {
            let vs = nn::VarStore::new(Device::Cpu);
            let net = QNetwork::new(&vs.root(), &config(dueling));
            let q = net.q_values(&Tensor::zeros([5, STATE_DIM], (Kind::Float, Device::Cpu)));
            assert_eq!(q.size(), vec![5, NUM_ACTIONS]);
        }
    }

    #[test]
    fn a_step_on_one_agent_leaves_another_untouched() {
        tch::manual_seed(7);
        let vs_a = nn::VarStore::new(Device::Cpu);
        let vs_b = nn::VarStore::new(Device::Cpu);
        let net_a = QNetwork::new(&vs_a.root(), &config(true));
        let net_b = QNetwork::new(&vs_b.root(), &config(true));
        let before_b: Vec<Tensor> = vs_b
            .trainable_variables()
            .iter()
            .map(|t| t.copy())
            .collect();
        let before_a: Vec<Tensor> = vs_a
            .trainable_variables()
            .iter()
            .map(|t| t.copy())
            .collect();
        let mut opt = nn::Adam::default().build(&vs_a, 1e-2).expect("adam");
        let states = Tensor::ones([4, STATE_DIM], (Kind::Float, Device::Cpu));
        let loss = net_a.q_values(&states).square().mean(Kind::Float);
        opt.backward_step(&loss);
        let _ = net_b.q_values(&states);
        for (before, after) in before_b.iter().zip(vs_b.trainable_variables()) {
            assert!(before.equal(&after), "agent b changed");
        }
        let moved = before_a
            .iter()
            .zip(vs_a.trainable_variables())
            .any(|(before, after)| !before.equal(&after));
        assert!(moved, "agent a did not learn");
    }
}
