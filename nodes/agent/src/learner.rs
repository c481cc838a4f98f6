//! Independent deep Q-learning for a whole team, one gradient step at a time.
//!
//! [`TeamLearner::update`] is the whole algorithm, top to bottom (cleanrl's
//! `dqn.py` in one function): sample, target under `no_grad`, gather, Huber
//! loss, Adam step, target sync. It runs every agent's update in the same
//! libtorch calls, and each agent's update is still its own:
//! - its minibatch comes from its own indices (see [`crate::replay`]);
//! - its Q-values and targets come from its own slices of the stacked
//!   online and target networks (see [`crate::network`]);
//! - the loss is the SUM over agents of each agent's MEAN Huber loss, so
//!   the gradient of agent `i`'s parameters is the gradient of agent `i`'s
//!   own loss, never mixed with a teammate's;
//! - Adam is elementwise (see [`crate::adam`]); there is no gradient
//!   clipping, which, taken over the whole team, would couple the agents.

use rand_chacha::ChaCha8Rng;
use tch::{Kind, Reduction, Tensor};

use crate::adam::FlatAdam;
use crate::cpu::FlushSubnormals;
use crate::network::TeamQNetwork;
use crate::replay::TeamReplay;
use crate::DqnConfig;

/// The learning rate for episode `episode` (0-based) of a run of
/// `episodes`: `learning_rate` while epsilon decays, then linear down to
/// `learning_rate_end` at the last episode.
pub fn learning_rate(config: &DqnConfig, episode: u64, episodes: u32) -> f64 {
    let hold = u64::from(config.epsilon_decay_episodes);
    let last = u64::from(episodes.saturating_sub(1));
    if episode <= hold || last <= hold {
        return config.learning_rate;
    }
    let t = (episode.min(last) - hold) as f64 / (last - hold) as f64;
    config.learning_rate + (config.learning_rate_end - config.learning_rate) * t
}

/// A team of independent DQN learners: online networks, target networks and
/// Adam state, all stacked on the agent axis.
#[derive(Debug)]
pub struct TeamLearner {
    config: DqnConfig,
    online: TeamQNetwork,
    target: TeamQNetwork,
    adam: FlatAdam,
    gradient_steps: u64,
}

impl TeamLearner {
    /// A learner starting from `online` (the target network starts as a copy).
    pub fn new(config: &DqnConfig, online: TeamQNetwork) -> Self {
        let target = online.duplicate(config, false);
        let adam = FlatAdam::new(online.numel(), config.learning_rate);
        Self {
            config: config.clone(),
            online,
            target,
            adam,
            gradient_steps: 0,
        }
    }

    /// One DQN gradient step for every agent; returns each agent's Huber
    /// loss `[A]` before the step. `rngs[i]` is agent `i`'s generator.
    pub fn update(&mut self, replay: &TeamReplay, rngs: &mut [ChaCha8Rng]) -> Tensor {
        let c = &self.config;
        // Adam's moments of dead units sit in the subnormal range; flushing
        // them is a third less CPU and the same weights (see crate::cpu).
        let _flush = FlushSubnormals::on_this_thread();

        // ALGO LOGIC: each agent samples its own minibatch from its memory.
        let batch = replay.sample(rngs, c.batch_size);

        // TD target r + gamma * max_a' Q_target(s', a'), no bootstrap past
        // the goal, from each agent's own target network.
        let td_target = tch::no_grad(|| {
            let next_q = self.target.q_values(&batch.next_states).amax(-1, false);
            &batch.rewards + next_q * &batch.continues * c.gamma
        });

        // Q(s, a) of the action each agent itself took.
        let q_taken = self
            .online
            .q_values(&batch.states)
            .gather(-1, &batch.actions.unsqueeze(-1), false)
            .squeeze_dim(-1);

        // Each agent's mean Huber loss; their sum keeps gradients per agent.
        let agent_losses = q_taken
            .huber_loss(&td_target, Reduction::None, c.huber_delta)
            .mean_dim(-1, false, Kind::Float);
        let loss = agent_losses.sum(Kind::Float);

        // Adam step on the flat buffer of every agent's parameters.
        let grads = Tensor::run_backward(&[&loss], &self.online.parameters(), false, false);
        let flat_grads = Tensor::cat(&grads.iter().map(|g| g.view([-1])).collect::<Vec<_>>(), 0);
        self.adam.step(self.online.flat_mut(), &flat_grads);

        // Hard target sync every `target_update_steps` gradient steps.
        self.gradient_steps += 1;
        if self
            .gradient_steps
            .is_multiple_of(u64::from(c.target_update_steps))
        {
            self.target.copy_from(&self.online);
        }
        agent_losses.detach()
    }

    /// Sets the Adam learning rate of the following updates (see
    /// [`learning_rate`]).
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        self.adam.set_learning_rate(learning_rate);
    }

    /// The online networks (what acts and what is saved).
    pub fn online(&self) -> &TeamQNetwork {
        &self.online
    }

    /// The target networks.
    pub fn target(&self) -> &TeamQNetwork {
        &self.target
    }

    /// The optimiser state.
    pub fn adam(&self) -> &FlatAdam {
        &self.adam
    }

    /// Gradient steps taken.
    pub fn gradient_steps(&self) -> u64 {
        self.gradient_steps
    }

    /// The learner's hyperparameters.
    pub fn config(&self) -> &DqnConfig {
        &self.config
    }

    /// Puts back what a checkpoint saved. The slices must have the team's
    /// parameter count (the checkpoint reader checks).
    pub fn restore(
        &mut self,
        online: &[f32],
        target: &[f32],
        adam_m: &[f32],
        adam_v: &[f32],
        adam_steps: u64,
        gradient_steps: u64,
    ) {
        self.online.load_flat(online);
        self.target.load_flat(target);
        self.adam.restore(adam_steps, adam_m, adam_v);
        self.gradient_steps = gradient_steps;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{AgentParams, STATE_DIM};
    use crate::rng::{agent_rng, team_rngs};
    use crate::test_support::tiny_config;

    const S: usize = STATE_DIM as usize;

    /// A memory of 40 varied transitions for `team` agents; agent 2's
    /// actions are shifted by `shift2`.
    fn replay_with(team: usize, reward_scale: f32, shift2: usize) -> TeamReplay {
        let mut replay = TeamReplay::new(64, team);
        for k in 0..40usize {
            let s: Vec<f32> = (0..S)
                .map(|j| ((k * 7 + j * 3) % 11) as f32 / 11.0)
                .collect();
            let t: Vec<f32> = (0..S).map(|j| ((k * 5 + j) % 13) as f32 / 13.0).collect();
            let actions: Vec<u8> = (0..team)
                .map(|i| ((k + 2 * i + if i == 2 { shift2 } else { 0 }) % 6) as u8)
                .collect();
            replay.push(
                &s,
                &actions,
                reward_scale * (k % 5) as f32,
                &t,
                k.is_multiple_of(9),
            );
        }
        replay
    }

    fn replay(team: usize, reward_scale: f32) -> TeamReplay {
        replay_with(team, reward_scale, 0)
    }

    fn learner(config: &DqnConfig, seed: u64, team: usize) -> TeamLearner {
        let online = TeamQNetwork::new_random(config, &mut team_rngs(seed, team), true);
        TeamLearner::new(config, online)
    }

    fn params(learner: &TeamLearner, agent: usize) -> AgentParams {
        learner.online().agent_params(agent)
    }

    #[test]
    fn an_update_of_one_agent_never_changes_another() {
        // Two identical teams. In the second, agent 2 differs three ways:
        // other initial weights, other actions in its memory, other
        // minibatch indices. After several updates agents 0 and 1 are bit
        // for bit those of the first team, and agent 2 is not.
        let config = tiny_config(true);
        let a_start = TeamQNetwork::new_random(&config, &mut team_rngs(5, 3), true);
        let mut b_agents: Vec<AgentParams> = (0..3).map(|i| a_start.agent_params(i)).collect();
        b_agents[2] =
            TeamQNetwork::new_random(&config, &mut team_rngs(77, 3), false).agent_params(2);
        let mut a = TeamLearner::new(&config, a_start);
        let mut b = TeamLearner::new(&config, TeamQNetwork::from_agents(&config, &b_agents, true));
        let (memory_a, memory_b) = (replay(3, 1.0), replay_with(3, 1.0, 3));
        let mut rngs_a = team_rngs(5, 3);
        let mut rngs_b = team_rngs(5, 3);
        rngs_b[2] = agent_rng(99, 2);
        for _ in 0..15 {
            let _ = a.update(&memory_a, &mut rngs_a);
            let _ = b.update(&memory_b, &mut rngs_b);
        }
        for agent in [0, 1] {
            assert_eq!(
                params(&a, agent),
                params(&b, agent),
                "agent {agent} was touched"
            );
        }
        assert_ne!(params(&a, 2), params(&b, 2));
        assert_ne!(
            params(&a, 0),
            a.target().agent_params(0),
            "no learning happened"
        );
    }

    #[test]
    fn a_stacked_agent_learns_what_it_would_learn_alone() {
        let config = tiny_config(true);
        let mut team = learner(&config, 8, 3);
        let alone_params = vec![params(&team, 1)];
        let mut alone = TeamLearner::new(
            &config,
            TeamQNetwork::from_agents(&config, &alone_params, true),
        );
        // Agent 1's memory, alone: the shared rows with agent 1's actions.
        let shared = replay(3, 1.0);
        let mut own = TeamReplay::new(64, 1);
        let rows = shared.contents();
        for k in 0..rows.len {
            own.push(
                &rows.states[k * S..(k + 1) * S],
                &[rows.actions[k * 3 + 1]],
                rows.rewards[k],
                &rows.next_states[k * S..(k + 1) * S],
                rows.terminals[k] == 1.0,
            );
        }
        let mut team_rngs_ = team_rngs(8, 3);
        let mut alone_rngs = vec![agent_rng(8, 1)];
        for _ in 0..12 {
            let _ = team.update(&shared, &mut team_rngs_);
            let _ = alone.update(&own, &mut alone_rngs);
        }
        let (x, y) = (params(&team, 1), params(&alone, 0));
        for ((wx, bx), (wy, by)) in x.layers.iter().zip(&y.layers) {
            for (p, q) in wx.iter().chain(bx).zip(wy.iter().chain(by)) {
                assert!((p - q).abs() < 1e-5, "{p} vs {q}");
            }
        }
        assert!(alone.gradient_steps() == 12 && team.gradient_steps() == 12);
    }

    #[test]
    fn the_learning_rate_holds_then_falls_to_its_end() {
        let mut config = tiny_config(true);
        config.learning_rate = 1e-3;
        config.learning_rate_end = 0.0;
        config.epsilon_decay_episodes = 10;
        let lr = |episode| learning_rate(&config, episode, 21);
        assert_eq!(lr(0), 1e-3);
        assert_eq!(lr(10), 1e-3);
        assert!((lr(15) - 0.5e-3).abs() < 1e-15);
        assert_eq!(lr(20), 0.0);
        assert_eq!(lr(99), 0.0);
        // No room to anneal: constant.
        assert_eq!(learning_rate(&config, 5, 8), 1e-3);
    }

    #[test]
    fn the_target_network_follows_every_target_update_steps() {
        let mut config = tiny_config(false);
        config.target_update_steps = 3;
        let mut l = learner(&config, 1, 2);
        let memory = replay(2, 1.0);
        let mut rngs = team_rngs(1, 2);
        let initial = l.target().flat_values();
        let _ = l.update(&memory, &mut rngs);
        let _ = l.update(&memory, &mut rngs);
        assert_eq!(l.target().flat_values(), initial);
        let _ = l.update(&memory, &mut rngs);
        assert_eq!(l.target().flat_values(), l.online().flat_values());
        assert_ne!(l.online().flat_values(), initial);
    }

    #[test]
    fn the_loss_falls_on_a_fixed_memory() {
        let mut config = tiny_config(true);
        config.target_update_steps = 10_000; // fixed targets: plain regression
        let mut l = learner(&config, 2, 2);
        let memory = replay(2, 1.0);
        let mut rngs = team_rngs(2, 2);
        let mean = |t: Tensor| t.mean(Kind::Float).double_value(&[]);
        let first: f64 = (0..5).map(|_| mean(l.update(&memory, &mut rngs))).sum();
        for _ in 0..200 {
            let _ = l.update(&memory, &mut rngs);
        }
        let last: f64 = (0..5).map(|_| mean(l.update(&memory, &mut rngs))).sum();
        assert!(last < first, "loss {first} -> {last}");
    }
}
