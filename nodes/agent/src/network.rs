//! The agents' Q-networks: for each agent an MLP from the 9-element state to
//! one Q-value per push region, with an optional dueling head.
//!
//! [`TeamWeights`] (an optimisation of the learner's loop, see [`crate::dqn`]) holds a
//! whole team's networks stacked on an agent axis, all
//! parameters in one flat `f32` buffer: layer `l` of agent `i` is slice `i` of
//! that layer's `[A, in, out]` weights and `[A, out]` biases. The slices never
//! mix: [`crate::kernels`] multiplies each agent's inputs by that agent's
//! weights only, so agent `i`'s Q-values (and, through them, its gradients)
//! depend on nothing but its own slice. The flat buffer is what the optimiser
//! and the checkpoints see.
//!
//! No libtorch here, nor anywhere on the learner's path: the arithmetic is
//! [`crate::kernels`]' (see there why). libtorch is the reference the tests
//! hold the kernels to (`network/reference.rs`: the same networks as
//! `baddbmm` layers and as `tch::nn` modules) and the yardstick of `boxpush
//! bench update`, so a process that only trains, evaluates or runs nodes never
//! loads it.
//!
//! Layers and their names are those of PyTorch `nn.Linear` modules named
//! `hidden0 .. hidden{k-1}`, `advantage` and (dueling) `value`, with weights
//! `[out, in]` in the files (see [`layer_specs`]).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::{DqnConfig, LayerDraw};

/// Length of the state vector: 8 obstacle segments and the heading.
pub const STATE_DIM: i64 = 9;
/// Number of actions: the six push regions.
pub const NUM_ACTIONS: i64 = 6;

/// One affine layer of an agent's network, like a PyTorch `nn.Linear`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayerSpec {
    /// Module name: `hidden0`, ..., `advantage`, `value`.
    pub name: String,
    /// Inputs of the layer.
    pub fan_in: i64,
    /// Outputs of the layer.
    pub fan_out: i64,
}

impl LayerSpec {
    /// Name of the weight tensor in an agent file, `<name>.weight`.
    pub fn weight_name(&self) -> String {
        format!("{}.weight", self.name)
    }
    /// Name of the bias tensor in an agent file, `<name>.bias`.
    pub fn bias_name(&self) -> String {
        format!("{}.bias", self.name)
    }
    /// Parameters of one agent's copy of the layer (weight and bias).
    pub fn numel(&self) -> i64 {
        self.fan_out * (self.fan_in + 1)
    }
}

/// The layers of one agent's network for `config`, input first: the hidden
/// layers, the advantage head (6 outputs) and, when dueling, the value head
/// (1 output). Without a dueling head the "advantage" head gives the
/// Q-values directly.
pub fn layer_specs(config: &DqnConfig) -> Vec<LayerSpec> {
    let mut specs = Vec::with_capacity(config.hidden_sizes.len() + 2);
    let mut width = STATE_DIM;
    for (layer, &hidden) in config.hidden_sizes.iter().enumerate() {
        specs.push(LayerSpec {
            name: format!("hidden{layer}"),
            fan_in: width,
            fan_out: hidden,
        });
        width = hidden;
    }
    specs.push(LayerSpec {
        name: "advantage".to_owned(),
        fan_in: width,
        fan_out: NUM_ACTIONS,
    });
    if config.dueling {
        specs.push(LayerSpec {
            name: "value".to_owned(),
            fan_in: width,
            fan_out: 1,
        });
    }
    specs
}

/// The parameters of one agent, in [`layer_specs`] order: for each layer
/// its weight in PyTorch's `[out, in]` row-major layout, then its bias.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentParams {
    /// `(weight, bias)` per layer.
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
}

/// One standard normal draw by Box-Muller from two uniforms of `rng`, with
/// `libm`'s `log` and `cos` (glibc's pick their code by CPU; these do not).
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    // 1 - u lies in (0, 1], so the logarithm is finite.
    let radius = (-2.0 * libm::log(1.0 - rng.random::<f64>())).sqrt();
    radius * libm::cos(std::f64::consts::TAU * rng.random::<f64>())
}

/// A team's Q-networks stacked on an agent axis (see the module docs).
#[derive(Debug)]
pub struct TeamWeights {
    team_size: i64,
    specs: Vec<LayerSpec>,
    hidden_layers: usize,
    dueling: bool,
    /// Every parameter of the team, layer by layer; within a layer every
    /// agent's weight `[in, out]` row-major, then every agent's bias `[out]`.
    flat: Vec<f32>,
}

impl TeamWeights {
    /// A team of `rngs.len()` freshly initialised networks: agent `i`'s
    /// weights are drawn from `rngs[i]` as `config.init` says, weight then
    /// bias, layer by layer.
    pub fn new_random(config: &DqnConfig, rngs: &mut [ChaCha8Rng]) -> Self {
        let specs = layer_specs(config);
        let agents: Vec<AgentParams> = rngs
            .iter_mut()
            .map(|rng| AgentParams {
                layers: specs
                    .iter()
                    .map(|spec| {
                        let (weights, biases) =
                            ((spec.fan_in * spec.fan_out) as usize, spec.fan_out as usize);
                        let uniform = |rng: &mut ChaCha8Rng, n: usize, bound: f32| -> Vec<f32> {
                            if bound == 0.0 {
                                return vec![0.0; n];
                            }
                            (0..n).map(|_| rng.random_range(-bound..bound)).collect()
                        };
                        let (weight, bias) = match config.init.layer_draw(spec.fan_in, spec.fan_out)
                        {
                            LayerDraw::Uniform { weight, bias } => {
                                let w = uniform(rng, weights, weight);
                                (w, uniform(rng, biases, bias))
                            }
                            LayerDraw::Normal { weight_std, bias } => (
                                (0..weights)
                                    .map(|_| (weight_std * standard_normal(rng)) as f32)
                                    .collect(),
                                vec![bias; biases],
                            ),
                        };
                        (weight, bias)
                    })
                    .collect(),
            })
            .collect();
        Self::from_agents(config, &agents)
    }

    /// A team whose agent `i` has the parameters `agents[i]`. The caller
    /// guarantees each matches [`layer_specs`] (the loaders check files
    /// before calling this).
    pub fn from_agents(config: &DqnConfig, agents: &[AgentParams]) -> Self {
        let specs = layer_specs(config);
        let team = agents.len();
        let mut flat =
            Vec::with_capacity(team * specs.iter().map(|s| s.numel() as usize).sum::<usize>());
        for (layer, spec) in specs.iter().enumerate() {
            let (fan_in, fan_out) = (spec.fan_in as usize, spec.fan_out as usize);
            // Stacked layout [A, in, out]: the transpose of each file's [out, in].
            for agent in agents {
                let weight = &agent.layers[layer].0;
                for i in 0..fan_in {
                    for o in 0..fan_out {
                        flat.push(weight[o * fan_in + i]);
                    }
                }
            }
            for agent in agents {
                flat.extend_from_slice(&agent.layers[layer].1);
            }
        }
        Self::from_flat(config, team as i64, flat)
    }

    /// A stack of several teams of one size: `members[m]`'s agent `i` is
    /// agent `m * n + i` of the result. Each member's parameters occupy the
    /// ranges [`Self::member_ranges`] gives, in its own flat order.
    pub fn stack(config: &DqnConfig, members: &[&TeamWeights]) -> Self {
        let specs = layer_specs(config);
        let team: i64 = members.iter().map(|m| m.team_size).sum();
        let total: usize = members.iter().map(|m| m.numel() as usize).sum();
        let mut flat = Vec::with_capacity(total);
        let mut offsets = vec![0usize; members.len()];
        for spec in &specs {
            for part in [spec.fan_in * spec.fan_out, spec.fan_out] {
                for (m, member) in members.iter().enumerate() {
                    let n = (member.team_size * part) as usize;
                    flat.extend_from_slice(&member.flat[offsets[m]..offsets[m] + n]);
                    offsets[m] += n;
                }
            }
        }
        Self::from_flat(config, team, flat)
    }

    /// The flat ranges of agents `first .. first + k` (a member of a stack),
    /// in that member's own flat order: for each layer its weights, then its
    /// biases. Concatenated, they are the member's team on its own.
    pub fn member_ranges(&self, first: usize, k: usize) -> Vec<std::ops::Range<usize>> {
        let team = self.team_size as usize;
        let mut ranges = Vec::with_capacity(2 * self.specs.len());
        let mut offset = 0usize;
        for spec in &self.specs {
            for part in [spec.fan_in * spec.fan_out, spec.fan_out] {
                let part = part as usize;
                ranges.push(offset + first * part..offset + (first + k) * part);
                offset += team * part;
            }
        }
        ranges
    }

    /// The team of `k` agents from flat values in its own layout (a
    /// member's parameters, concatenated from [`Self::member_ranges`]).
    pub fn from_values(config: &DqnConfig, k: usize, values: &[f32]) -> Self {
        Self::from_flat(config, k as i64, values.to_vec())
    }

    /// The flat buffer's elements.
    pub fn flat_slice(&self) -> &[f32] {
        &self.flat
    }

    /// The flat buffer's elements, to write in place (the optimiser, the
    /// target sync, a checkpoint's restore).
    pub fn flat_slice_mut(&mut self) -> &mut [f32] {
        &mut self.flat
    }

    /// Wraps a flat parameter buffer in the stacked layout (see `flat`).
    fn from_flat(config: &DqnConfig, team_size: i64, flat: Vec<f32>) -> Self {
        Self {
            team_size,
            hidden_layers: config.hidden_sizes.len(),
            dueling: config.dueling,
            specs: layer_specs(config),
            flat,
        }
    }

    /// Number of agents.
    pub fn team_size(&self) -> usize {
        self.team_size as usize
    }

    /// True when the networks have a value head besides the advantage head.
    pub fn is_dueling(&self) -> bool {
        self.dueling
    }

    /// Hidden layers per network.
    pub fn hidden_layers(&self) -> usize {
        self.hidden_layers
    }

    /// The layers of every agent's network.
    pub fn specs(&self) -> &[LayerSpec] {
        &self.specs
    }

    /// Number of parameters of the whole team.
    pub fn numel(&self) -> i64 {
        self.team_size * self.specs.iter().map(LayerSpec::numel).sum::<i64>()
    }

    /// Overwrites every parameter with `other`'s (the target-network sync).
    pub fn copy_from(&mut self, other: &TeamWeights) {
        self.flat.copy_from_slice(&other.flat);
    }

    /// A copy with its own memory.
    pub fn duplicate(&self) -> Self {
        Self {
            team_size: self.team_size,
            specs: self.specs.clone(),
            hidden_layers: self.hidden_layers,
            dueling: self.dueling,
            flat: self.flat.clone(),
        }
    }

    /// Replaces the flat buffer's contents with `values` (from a
    /// checkpoint); `values` must have [`Self::numel`] elements.
    pub fn load_flat(&mut self, values: &[f32]) {
        self.flat.copy_from_slice(values);
    }

    /// The flat buffer's contents.
    pub fn flat_values(&self) -> Vec<f32> {
        self.flat.clone()
    }

    /// Agent `agent`'s parameters in PyTorch layout (see [`AgentParams`]).
    pub fn agent_params(&self, agent: usize) -> AgentParams {
        let flat = &self.flat;
        let team = self.team_size as usize;
        let mut offset = 0usize;
        let mut layers = Vec::with_capacity(self.specs.len());
        for spec in &self.specs {
            let (fan_in, fan_out) = (spec.fan_in as usize, spec.fan_out as usize);
            let w_start = offset + agent * fan_in * fan_out;
            let mut weight = vec![0.0; fan_in * fan_out];
            for i in 0..fan_in {
                for o in 0..fan_out {
                    weight[o * fan_in + i] = flat[w_start + i * fan_out + o];
                }
            }
            offset += team * fan_in * fan_out;
            let b_start = offset + agent * fan_out;
            let bias = flat[b_start..b_start + fan_out].to_vec();
            offset += team * fan_out;
            layers.push((weight, bias));
        }
        AgentParams { layers }
    }
}

#[cfg(test)]
pub(crate) mod reference;

#[cfg(test)]
mod tests {
    use super::reference::{LibtorchAgent, LibtorchTeam};
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::tiny_config;
    use tch::nn;
    use tch::nn::OptimizerConfig;
    use tch::Device;
    use tch::{Kind, Tensor};

    fn random_states(batch: i64) -> Tensor {
        tch::manual_seed(3);
        Tensor::rand([batch, STATE_DIM], (Kind::Float, Device::Cpu)) * 2.0 - 1.0
    }

    #[test]
    fn outputs_one_q_value_per_region() {
        for dueling in [false, true] {
            let config = tiny_config(dueling);
            let team = TeamWeights::new_random(&config, &mut team_rngs(0, 3));
            let x = random_states(5)
                .unsqueeze(0)
                .expand([3, 5, STATE_DIM], false);
            assert_eq!(
                LibtorchTeam::of(&team).q_values(&x).size(),
                vec![3, 5, NUM_ACTIONS]
            );
            let vs = nn::VarStore::new(Device::Cpu);
            let net = LibtorchAgent::new(&vs.root(), &config);
            assert_eq!(net.q_values(&random_states(5)).size(), vec![5, NUM_ACTIONS]);
        }
    }

    #[test]
    fn each_initialisation_draws_in_its_own_range() {
        // Per layer: (largest |weight|, largest |bias|) against the rule's bounds.
        let extremes = |init: crate::WeightInit| {
            let config = DqnConfig {
                init,
                ..tiny_config(true)
            };
            let team = TeamWeights::new_random(&config, &mut team_rngs(2, 4));
            let specs = team.specs().to_vec();
            (0..4)
                .flat_map(|agent| {
                    let params = team.agent_params(agent);
                    specs
                        .clone()
                        .into_iter()
                        .zip(params.layers)
                        .map(|(spec, (w, b))| {
                            let max = |v: &[f32]| v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
                            (spec.fan_in, spec.fan_out, max(&w), max(&b))
                        })
                })
                .collect::<Vec<_>>()
        };
        for (fan_in, fan_out, w, b) in extremes(crate::WeightInit::GlorotUniform) {
            let limit = (6.0 / (fan_in + fan_out) as f32).sqrt();
            assert!(
                w < limit && w > 0.5 * limit,
                "{fan_in}x{fan_out}: |w| up to {w}, limit {limit}"
            );
            assert_eq!(b, 0.0, "Keras' Dense starts its biases at zero");
        }
        for (fan_in, fan_out, w, b) in extremes(crate::WeightInit::TorchDefault) {
            let limit = 1.0 / (fan_in as f32).sqrt();
            assert!(
                w < limit && w > 0.5 * limit,
                "{fan_in}x{fan_out}: |w| up to {w}, limit {limit}"
            );
            assert!(
                b < limit && b > 0.0,
                "{fan_in}x{fan_out}: |b| up to {b}, limit {limit}"
            );
        }
        // The TF1 graph's: weights normal(0, 0.3), every bias 0.1.
        let config = DqnConfig {
            init: crate::WeightInit::Tf1Normal,
            ..tiny_config(true)
        };
        let team = TeamWeights::new_random(&config, &mut team_rngs(2, 40));
        let mut weights = Vec::new();
        for agent in 0..40 {
            for (w, b) in team.agent_params(agent).layers {
                assert!(b.iter().all(|&x| x == crate::TF1_BIAS), "biases {b:?}");
                weights.extend(w.iter().map(|&x| f64::from(x)));
            }
        }
        let n = weights.len() as f64;
        let mean = weights.iter().sum::<f64>() / n;
        let std = (weights.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        // Thousands of draws: the mean within 4 standard errors of 0, the
        // spread within 5 % of 0.3, and some draws beyond 2 sigma (not uniform).
        assert!(
            mean.abs() < 4.0 * 0.3 / n.sqrt(),
            "mean {mean} of {n} draws"
        );
        assert!(
            (std / crate::TF1_WEIGHT_STD - 1.0).abs() < 0.05,
            "std {std}"
        );
        let beyond = weights.iter().filter(|x| x.abs() > 0.6).count() as f64 / n;
        assert!((0.03..0.07).contains(&beyond), "{beyond} beyond 2 sigma");
    }

    #[test]
    fn the_files_layout_round_trips_through_the_stacked_one() {
        let config = tiny_config(true);
        let team = TeamWeights::new_random(&config, &mut team_rngs(4, 3));
        let agents: Vec<AgentParams> = (0..3).map(|i| team.agent_params(i)).collect();
        let again = TeamWeights::from_agents(&config, &agents);
        assert_eq!(team.flat_values(), again.flat_values());
        assert_ne!(agents[0], agents[1], "agents of one team start alike");
    }

    #[test]
    fn each_slice_is_that_agents_own_network() {
        // Agent i's Q-values from the stack equal those of a lone LibtorchAgent (libtorch)
        // holding agent i's parameters, whatever the other agents hold.
        let config = tiny_config(true);
        let team = TeamWeights::new_random(&config, &mut team_rngs(1, 3));
        let states = random_states(7);
        let stacked =
            LibtorchTeam::of(&team).q_values(&states.unsqueeze(0).expand([3, 7, STATE_DIM], false));
        for agent in 0..3 {
            let mut vs = nn::VarStore::new(Device::Cpu);
            let net = LibtorchAgent::new(&vs.root(), &config);
            let params = team.agent_params(agent);
            let mut named = vs.variables();
            for (spec, (weight, bias)) in team.specs().iter().zip(&params.layers) {
                let w = Tensor::from_slice(weight).view([spec.fan_out, spec.fan_in]);
                tch::no_grad(|| {
                    named
                        .get_mut(&spec.weight_name())
                        .expect("weight")
                        .copy_(&w);
                    named
                        .get_mut(&spec.bias_name())
                        .expect("bias")
                        .copy_(&Tensor::from_slice(bias));
                });
            }
            vs.freeze();
            let alone = net.q_values(&states);
            let diff = (alone - stacked.get(agent as i64))
                .abs()
                .max()
                .double_value(&[]);
            assert!(diff < 1e-5, "agent {agent}: {diff}");
        }
    }

    #[test]
    fn a_step_on_one_lone_network_leaves_another_untouched() {
        let config = tiny_config(true);
        tch::manual_seed(7);
        let vs_a = nn::VarStore::new(Device::Cpu);
        let vs_b = nn::VarStore::new(Device::Cpu);
        let net_a = LibtorchAgent::new(&vs_a.root(), &config);
        let net_b = LibtorchAgent::new(&vs_b.root(), &config);
        let copy = |vs: &nn::VarStore| -> Vec<Tensor> {
            vs.trainable_variables().iter().map(|t| t.copy()).collect()
        };
        let (before_a, before_b) = (copy(&vs_a), copy(&vs_b));
        let mut opt = nn::Adam::default().build(&vs_a, 1e-2).expect("adam");
        let states = Tensor::ones([4, STATE_DIM], (Kind::Float, Device::Cpu));
        opt.backward_step(&net_a.q_values(&states).square().mean(Kind::Float));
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
