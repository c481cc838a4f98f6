//! The frozen policy: a trained agent acting greedily, in plain Rust. Its network's
//! forward pass on one state, without the learner's stack or libtorch; it explores and
//! learns nothing.
//!
//! An optimisation of the learner's act step ([`crate::dqn`]) for frozen weights: a
//! greedy agent decides one state at a time, and at that size libtorch's per-call
//! dispatch costs more than the arithmetic (about 15 small calls per decision; with ten
//! agent processes on two cores that halved the lockstep rate). The pass here is
//! 9-64-64-6 multiply-adds in `f32`, in a fixed order, so every caller that acts greedily
//! — [`crate::evaluate_greedy`] in-process and the agent nodes over DDS — gets
//! bit-identical Q-values and actions from it. Equivalence tests, below: it is the
//! learner's own forward pass ([`crate::kernels`]) bit for bit
//! (`the_forward_pass_is_the_greedy_policys_bit_for_bit`), and libtorch's to rounding
//! (`the_plain_forward_pass_is_libtorchs_to_rounding`).

use crate::network::{AgentParams, TeamWeights, NUM_ACTIONS, STATE_DIM};
use crate::DqnConfig;

/// The frozen policy: one agent's network, for greedy decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// `(weight [out][in] row-major, bias [out])` per layer: hidden layers, the advantage
    /// head and, when dueling, the value head.
    layers: Vec<(Vec<f32>, Vec<f32>)>,
    dueling: bool,
}

const ACTIONS: usize = NUM_ACTIONS as usize;

impl Policy {
    /// The policy of an agent with `params` (which match `config`'s network, as the
    /// loaders check).
    pub fn new(config: &DqnConfig, params: &AgentParams) -> Self {
        Self {
            layers: params.layers.clone(),
            dueling: config.dueling,
        }
    }

    /// The policy of agent `agent` of `team` as it is now.
    pub fn of_team_member(team: &TeamWeights, agent: usize) -> Self {
        Self {
            layers: team.agent_params(agent).layers,
            dueling: team.is_dueling(),
        }
    }

    /// The Q-values of the six actions in `state`.
    pub fn q_values(&self, state: &[f32; STATE_DIM as usize]) -> [f32; ACTIONS] {
        let heads = if self.dueling { 2 } else { 1 };
        let hidden = self.layers.len().saturating_sub(heads);
        let mut x: Vec<f32> = state.to_vec();
        for (weight, bias) in &self.layers[..hidden] {
            x = affine(weight, bias, &x);
            for v in &mut x {
                *v = v.max(0.0);
            }
        }
        let mut q = [0.0f32; ACTIONS];
        let Some((weight, bias)) = self.layers.get(hidden) else {
            return q;
        };
        for (o, slot) in q.iter_mut().enumerate() {
            *slot = dot(weight, bias, &x, o);
        }
        if self.dueling {
            if let Some((weight, bias)) = self.layers.get(hidden + 1) {
                let value = dot(weight, bias, &x, 0);
                let mean = q.iter().sum::<f32>() / ACTIONS as f32;
                for v in &mut q {
                    *v = value + (*v - mean);
                }
            }
        }
        q
    }

    /// The greedy action 0..6 in `state` (the lowest action wins a tie) and the Q-values.
    pub fn act(&self, state: &[f32; STATE_DIM as usize]) -> (u8, [f32; ACTIONS]) {
        let q = self.q_values(state);
        (argmax(&q), q)
    }
}

/// The first index of the largest value.
pub fn argmax(q: &[f32; ACTIONS]) -> u8 {
    let mut best = 0;
    for (i, v) in q.iter().enumerate() {
        if *v > q[best] {
            best = i;
        }
    }
    best as u8
}

fn dot(weight: &[f32], bias: &[f32], x: &[f32], out: usize) -> f32 {
    let row = &weight[out * x.len()..(out + 1) * x.len()];
    let mut sum = bias[out];
    for (w, v) in row.iter().zip(x) {
        sum += w * v;
    }
    sum
}

fn affine(weight: &[f32], bias: &[f32], x: &[f32]) -> Vec<f32> {
    (0..bias.len()).map(|o| dot(weight, bias, x, o)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::{batch_q_values, StackShape};
    use crate::network::layer_specs;
    use crate::rng::{stream_rng, team_rngs};
    use crate::test_support::tiny_config;
    use rand::Rng;

    /// The learner's forward pass (the trainer's, over a batch of states) is the
    /// policy's, bit for bit, so training, evaluation and the agent nodes act alike.
    #[test]
    fn the_forward_pass_is_the_greedy_policys_bit_for_bit() {
        for (dueling, hidden) in [(true, vec![16, 8]), (false, vec![12]), (true, vec![64, 64])] {
            let mut config = tiny_config(dueling);
            config.hidden_sizes = hidden;
            let team = TeamWeights::new_random(&config, &mut team_rngs(7, 3));
            let specs = layer_specs(&config);
            let shape = StackShape::new(&specs, config.hidden_sizes.len(), dueling, 3);
            let mut rng = stream_rng(2, 3);
            let rows = 13;
            let states: Vec<f32> = (0..rows * 9).map(|_| rng.random_range(-1.0..1.0)).collect();
            for agent in 0..3 {
                let batch = batch_q_values(&shape, team.flat_slice(), agent, &states, rows);
                let policy = Policy::new(&config, &team.agent_params(agent));
                for i in 0..rows {
                    let state: [f32; 9] = states[i * 9..(i + 1) * 9].try_into().expect("row");
                    let q = policy.q_values(&state);
                    let ours = &batch[i * ACTIONS..(i + 1) * ACTIONS];
                    assert_eq!(
                        ours.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        q.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        "agent {agent} row {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_plain_forward_pass_is_libtorchs_to_rounding() {
        for dueling in [true, false] {
            let config = tiny_config(dueling);
            let team = TeamWeights::new_random(&config, &mut team_rngs(5, 3));
            let mut rng = stream_rng(1, 7);
            let (mut agree, mut total) = (0, 0);
            for _ in 0..300 {
                let state: [f32; 9] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let x = tch::Tensor::from_slice(&state)
                    .view([1, 1, 9])
                    .expand([3, 1, 9], false);
                let reference = crate::network::reference::LibtorchTeam::of(&team);
                let torch_q = Vec::<f32>::try_from(&reference.q_values(&x).view([-1])).expect("q");
                for agent in 0..3 {
                    let policy = Policy::new(&config, &team.agent_params(agent));
                    let (action, q) = policy.act(&state);
                    for (a, b) in q.iter().zip(&torch_q[agent * 6..agent * 6 + 6]) {
                        assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} vs {b}");
                    }
                    let torch_best = reference.greedy_actions(&state)[agent] as u8;
                    total += 1;
                    agree += usize::from(action == torch_best);
                }
            }
            // Only exact near-ties could differ; random networks have none.
            assert_eq!(agree, total);
        }
    }

    #[test]
    fn ties_go_to_the_lowest_action() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 0.0, 3.0, -1.0]), 1);
        assert_eq!(argmax(&[0.0; 6]), 0);
    }
}
