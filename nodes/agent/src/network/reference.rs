//! The networks in libtorch, for the tests only: the yardstick that the plain-Rust kernels,
//! the greedy policy and the weight files are held to.
//!
//! [`LibtorchTeam`] is a [`TeamWeights`] as libtorch tensors, one `baddbmm` per layer on
//! `[A, in, out]` weights and `[A, 1, out]` biases, whose parameters autograd can
//! differentiate. [`LibtorchAgent`] is one agent's network as a `tch::nn` module whose variables
//! are named like the trainer's agent files, so `VarStore::load("agent_<i>.safetensors")`
//! fills it.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::{layer_specs, LayerSpec, TeamWeights, STATE_DIM};
use crate::DqnConfig;

/// Q-values from the last hidden features: the advantage head, plus the value head minus
/// the mean advantage when dueling (Wang et al. 2016).
fn combine_heads(advantage: Tensor, value: Option<Tensor>) -> Tensor {
    match value {
        Some(value) => value + &advantage - advantage.mean_dim(-1, true, Kind::Float),
        None => advantage,
    }
}

/// A team's networks as libtorch leaf tensors (copies of its flat buffer).
pub struct LibtorchTeam {
    /// Weight `[A, in, out]`, then bias `[A, 1, out]`, layer by layer.
    params: Vec<Tensor>,
    hidden_layers: usize,
    dueling: bool,
}

impl LibtorchTeam {
    /// `team`'s parameters as it holds them now; each a leaf that requires grad.
    pub fn of(team: &TeamWeights) -> Self {
        let agents = team.team_size() as i64;
        let flat = team.flat_slice();
        let mut params = Vec::new();
        let mut offset = 0usize;
        for spec in team.specs() {
            for shape in [
                [agents, spec.fan_in, spec.fan_out],
                [agents, 1, spec.fan_out],
            ] {
                let n = shape.iter().product::<i64>() as usize;
                let t = Tensor::from_slice(&flat[offset..offset + n])
                    .view(shape)
                    .set_requires_grad(true);
                params.push(t);
                offset += n;
            }
        }
        Self {
            params,
            hidden_layers: team.hidden_layers(),
            dueling: team.is_dueling(),
        }
    }

    /// The parameters, in flat order.
    pub fn parameters(&self) -> &[Tensor] {
        &self.params
    }

    /// Q-values `[A, B, 6]` for states `[A, B, 9]`: agent `i` on row `i`.
    pub fn q_values(&self, states: &Tensor) -> Tensor {
        let affine = |layer: usize, x: &Tensor| {
            self.params[2 * layer + 1].baddbmm(x, &self.params[2 * layer], 1.0, 1.0)
        };
        let mut x = states.shallow_clone();
        for layer in 0..self.hidden_layers {
            x = affine(layer, &x).relu();
        }
        let advantage = affine(self.hidden_layers, &x);
        let value = self.dueling.then(|| affine(self.hidden_layers + 1, &x));
        combine_heads(advantage, value)
    }

    /// Greedy actions `[A][B]` (agent-major) for states `[B, 9]` row-major shared by all.
    pub fn greedy_actions(&self, states: &[f32]) -> Vec<i64> {
        let batch = (states.len() as i64) / STATE_DIM;
        let agents = self.params[0].size()[0];
        tch::no_grad(|| {
            let x = Tensor::from_slice(states)
                .view([1, batch, STATE_DIM])
                .expand([agents, batch, STATE_DIM], false);
            let actions = self.q_values(&x).argmax(-1, false);
            Vec::<i64>::try_from(&actions.view([-1])).expect("an i64 tensor")
        })
    }
}

/// One agent's network on its own (a `tch::nn` module).
#[derive(Debug)]
pub struct LibtorchAgent {
    trunk: nn::Sequential,
    advantage: nn::Linear,
    value: Option<nn::Linear>,
}

impl LibtorchAgent {
    /// Builds the network's variables under `path`.
    pub fn new(path: &nn::Path, config: &DqnConfig) -> Self {
        let specs = layer_specs(config);
        let linear = |spec: &LayerSpec| {
            nn::linear(
                path / spec.name.as_str(),
                spec.fan_in,
                spec.fan_out,
                Default::default(),
            )
        };
        let hidden = config.hidden_sizes.len();
        let mut trunk = nn::seq();
        for spec in &specs[..hidden] {
            trunk = trunk.add(linear(spec)).add_fn(|x| x.relu());
        }
        Self {
            trunk,
            advantage: linear(&specs[hidden]),
            value: specs.get(hidden + 1).map(linear),
        }
    }

    /// Q-values, shape `[batch, 6]`, for states of shape `[batch, 9]`.
    pub fn q_values(&self, states: &Tensor) -> Tensor {
        let features = self.trunk.forward(states);
        let advantage = self.advantage.forward(&features);
        combine_heads(advantage, self.value.as_ref().map(|v| v.forward(&features)))
    }
}
