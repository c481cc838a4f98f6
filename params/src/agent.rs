//! Every hyperparameter of the agent's learning, in one documented struct.
//! Values come from the `agent: ros__parameters: dqn:` section of a task
//! config; none are in the paper, so each is a reconstruction (see
//! docs/task-model.md).

use std::num::NonZeroU32;

use serde::{Deserialize, Serialize};

/// Hyperparameters of one agent's deep Q-learning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnConfig {
    /// Widths of the hidden layers of the Q-network MLP (9 inputs, 6 outputs).
    pub hidden_sizes: Vec<i64>,
    /// Split the last hidden layer into a value and an advantage head
    /// (dueling architecture): Q = V + A - mean(A).
    pub dueling: bool,
    /// Adam learning rate while epsilon decays.
    pub learning_rate: f64,
    /// Adam learning rate at the last training episode: after
    /// `epsilon_decay_episodes` the rate falls linearly from
    /// `learning_rate` to this (equal to `learning_rate` for a constant
    /// rate). Annealing it makes the final greedy policy the one the last
    /// episodes ran: with a large rate, updates within an episode steer
    /// the team out of trouble that the frozen network would stay in.
    pub learning_rate_end: f64,
    /// Discount factor per step.
    pub gamma: f64,
    /// How fresh networks draw their parameters: `torch_default` (the
    /// default), `glorot_uniform` (the authors' Keras layers) or
    /// `tf1_normal` (their commented-out TensorFlow 1 graph; see [`WeightInit`]).
    #[serde(default)]
    pub init: WeightInit,
    /// The TD loss: `huber` (the default) or `mse`, the authors' (see [`TdLoss`]).
    #[serde(default)]
    pub loss: TdLoss,
    /// Huber loss transition point between quadratic and linear, in Q units
    /// (unused with `loss: mse`).
    pub huber_delta: f64,
    /// What the TD target is at a transition that ended the episode (goal
    /// or collision): `reward` (the default: the reward alone) or
    /// `bootstrap` (the reward plus the discounted next-state value, as if
    /// the episode went on; see [`TerminalTarget`]).
    #[serde(default)]
    pub terminal_target: TerminalTarget,
    /// Adam's form: `pytorch` (the default) or `keras`, the authors' (see [`AdamForm`]).
    /// Left out of a written config when it is the default.
    #[serde(default, skip_serializing_if = "AdamForm::is_pytorch")]
    pub adam: AdamForm,
    /// Exploration rate at the first episode.
    pub epsilon_start: f64,
    /// Exploration rate after the decay.
    pub epsilon_end: f64,
    /// Episodes over which epsilon decays linearly from start to end
    /// (unused when `epsilon_decay_steps` is set).
    pub epsilon_decay_episodes: u32,
    /// When above 0, epsilon decays per environment step instead of per
    /// episode: linearly from start to end over this many of the seed's
    /// steps (over all its worlds) after `random_steps` (the authors':
    /// 100,000 after 2,000).
    #[serde(default)]
    pub epsilon_decay_steps: u32,
    /// The seed's first environment steps act uniformly at random,
    /// whatever epsilon says (the authors' 2,000 `pre_train_steps`).
    #[serde(default)]
    pub random_steps: u32,
    /// Transitions the replay memory holds (oldest are overwritten).
    pub replay_capacity: usize,
    /// Transitions sampled for one gradient step.
    pub batch_size: usize,
    /// Transitions collected before the first gradient step (counted as
    /// collected, so it may exceed `replay_capacity`).
    pub learning_starts: usize,
    /// Environment steps between gradient steps.
    pub train_every_steps: u32,
    /// Gradient steps between copies of the online network into the target network.
    pub target_update_steps: u32,
}

/// Which TD loss each agent minimises, against the target
/// `r + gamma * max_a' Q_target(s', a') * continue`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// The mean over the batch of the Huber loss at the action taken, with
    /// transition point `huber_delta`.
    #[default]
    Huber,
    /// The authors' loss (`old_code/Boxer.py`): the mean squared difference
    /// between Q and a target that equals Q except at the action taken, over
    /// the batch AND all six actions. Per sample that is `d^2 / 6`, and the
    /// gradient at the action taken `2 d / (6 batch)`.
    Mse,
}

/// The TD target at a transition that ended the episode at the goal or in a
/// collision (the step cap only truncates, and always bootstraps).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalTarget {
    /// `r`: nothing follows the end (the authors' Keras `learn`, with its
    /// `(1 - done)`).
    #[default]
    Reward,
    /// `r + gamma * max_a' Q_target(s', a')`, as at any other step: the
    /// DQN that the authors' TensorFlow 1 learner descends from
    /// (MorvanZhou's `RL_brain.py`, whose initialisers and dueling heads
    /// `Boxer.py`'s commented-out graph repeats, and whose memory rows
    /// `[s, a, r, s_]` that file's comment still describes) has no
    /// terminal mask. Which one made the authors' numbers is not recorded.
    Bootstrap,
}

/// Which Adam the agents step with. Both use betas 0.9 and 0.999 and the bias
/// corrections; they differ in where the small denominator term goes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdamForm {
    /// `torch.optim.Adam`: `p -= lr / (1 - b1^t) * m / (sqrt(v / (1 - b2^t)) + 1e-8)`.
    #[default]
    Pytorch,
    /// `tf.keras.optimizers.Adam`, which the authors' `old_code/Boxer.py` builds with
    /// only a learning rate: `p -= lr * sqrt(1 - b2^t) / (1 - b1^t) * m / (sqrt(v) +
    /// 1e-7)`, the "epsilon hat" of Kingma & Ba's section 2. Its term is ten times
    /// PyTorch's and is not scaled by the bias correction, so early steps and
    /// parameters with tiny gradients move less.
    Keras,
}

impl AdamForm {
    /// Whether this is the default, PyTorch's.
    pub fn is_pytorch(&self) -> bool {
        *self == AdamForm::Pytorch
    }
}

/// How a fresh network's weights and biases are drawn, layer by layer, from
/// the agent's own generator (weight first, then bias, so a seed gives the
/// same network on every machine).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightInit {
    /// PyTorch's `nn.Linear` default: weight and bias uniform in
    /// +/- 1/sqrt(fan_in).
    #[default]
    TorchDefault,
    /// Keras' `Dense` default, which the authors' `old_code/Boxer.py` uses
    /// (`layers.Dense` with no initialiser given): weight uniform in
    /// +/- sqrt(6 / (fan_in + fan_out)) (Glorot), bias zero.
    GlorotUniform,
    /// The TensorFlow 1 graph that the same file keeps commented out
    /// (`_build_net`: `tf.random_normal_initializer(0., 0.3)` for weights,
    /// `tf.constant_initializer(0.1)` for biases), and that the saver calls in
    /// their `run_this.py` belong to: weight normal with mean 0 and standard
    /// deviation [`TF1_WEIGHT_STD`], bias [`TF1_BIAS`]. The normal draws are
    /// Box-Muller on two uniforms with `libm`'s `log` and `cos`, so the same
    /// seed gives the same weights on every CPU.
    Tf1Normal,
}

/// [`WeightInit::Tf1Normal`]'s weight standard deviation.
pub const TF1_WEIGHT_STD: f64 = 0.3;
/// [`WeightInit::Tf1Normal`]'s bias.
pub const TF1_BIAS: f32 = 0.1;

/// How one layer's parameters are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LayerDraw {
    /// Weights uniform in +/- `weight`, biases uniform in +/- `bias` (all
    /// zero for a bound of 0).
    Uniform {
        /// The weights' half-width.
        weight: f32,
        /// The biases' half-width.
        bias: f32,
    },
    /// Weights normal(0, `weight_std`), biases all `bias`.
    Normal {
        /// The weights' standard deviation.
        weight_std: f64,
        /// Every bias.
        bias: f32,
    },
}

impl WeightInit {
    /// How a layer of `fan_in` inputs and `fan_out` outputs is drawn.
    pub fn layer_draw(self, fan_in: i64, fan_out: i64) -> LayerDraw {
        match self {
            Self::TorchDefault => {
                let bound = 1.0 / (fan_in as f32).sqrt();
                LayerDraw::Uniform {
                    weight: bound,
                    bias: bound,
                }
            }
            Self::GlorotUniform => LayerDraw::Uniform {
                weight: (6.0 / (fan_in + fan_out) as f32).sqrt(),
                bias: 0.0,
            },
            Self::Tf1Normal => LayerDraw::Normal {
                weight_std: TF1_WEIGHT_STD,
                bias: TF1_BIAS,
            },
        }
    }
}

/// How long and how wide one training run is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerParams {
    /// Team size trained by default (the paper's "large team").
    pub team_size: u32,
    /// Training episodes per seed.
    pub episodes: u32,
    /// Number of seeds trained by default (seeds 0..seeds).
    pub seeds: u32,
    /// Episodes between atomic checkpoints. A checkpoint is written at the
    /// end of the first round of episodes that reaches the next multiple.
    pub checkpoint_every_episodes: u32,
    /// Box worlds each seed runs side by side (E). Every step, one forward
    /// pass picks the actions of all agents in all of them. The E episodes
    /// of a round start together; the next round starts when all have
    /// ended. Part of the config because it changes what is learnt (the
    /// order in which transitions reach the replay memory).
    pub envs_per_seed: NonZeroU32,
    /// A seed counts as trained when its team's greedy score (the share of evaluation runs
    /// from random initial regions that reach the goal) is at least this, 0..1: the
    /// criterion the summary of `boxpush train` and the `predict` workflow use.
    pub success_score: f64,
}
