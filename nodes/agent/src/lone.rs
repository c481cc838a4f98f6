//! One agent on its own, as an agent node runs it in its own process: the same network,
//! replay memory, DQN update, exploration and schedules as the in-process trainer, with a
//! team of one on the agent axis.
//!
//! Nothing here is a second implementation: [`LoneAgent`] holds a [`TeamLearner`] of one
//! agent, so its forward pass is the very code the trainer runs ([`crate::kernels`], which
//! is [`crate::evaluate_greedy`]'s `GreedyPolicy` bit for bit and does not depend on how
//! many agents are stacked), and its update is [`TeamLearner::update`]. Agent `i` draws from [`agent_rng`]`(seed, i)`, the stream the
//! trainer gives agent `i`.

use rand_chacha::ChaCha8Rng;

use crate::epsilon::epsilon_greedy;
use crate::learner::{learning_rate, TeamLearner};
use crate::network::{AgentParams, TeamQNetwork, NUM_ACTIONS, STATE_DIM};
use crate::policy::{argmax, GreedyPolicy};
use crate::replay::TeamReplay;
use crate::rng::agent_rng;
use crate::DqnConfig;

/// One step's decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Q-values of actions 0..6 (regions 1..6) in the state.
    pub q_values: [f32; NUM_ACTIONS as usize],
    /// The action taken, 0..6 (region = action + 1).
    pub action: u8,
    /// True when the action was drawn at random rather than the argmax.
    pub explored: bool,
}

/// One independent learner.
#[derive(Debug)]
pub struct LoneAgent {
    config: DqnConfig,
    /// The greedy forward pass of the network as it is, rebuilt after learning changed it.
    policy: GreedyPolicy,
    policy_stale: bool,
    learner: TeamLearner,
    replay: TeamReplay,
    rng: [ChaCha8Rng; 1],
    steps_owed: u64,
    transitions: u64,
}

impl LoneAgent {
    /// Agent `index` of a run seeded `seed`, with freshly initialised weights (the
    /// trainer's initialisation for that agent).
    pub fn new_random(config: &DqnConfig, seed: u64, index: usize) -> Self {
        let mut rng = [agent_rng(seed, index)];
        let online = TeamQNetwork::new_random(config, &mut rng);
        Self::with_network(config, online, rng)
    }

    /// Agent `index` starting from trained `params` (e.g. from
    /// [`crate::weights::load_agent`]); exploration and minibatches draw from the agent's
    /// stream of `seed`.
    pub fn from_params(config: &DqnConfig, params: &AgentParams, seed: u64, index: usize) -> Self {
        let online = TeamQNetwork::from_agents(config, std::slice::from_ref(params));
        Self::with_network(config, online, [agent_rng(seed, index)])
    }

    fn with_network(config: &DqnConfig, online: TeamQNetwork, rng: [ChaCha8Rng; 1]) -> Self {
        Self {
            config: config.clone(),
            policy: GreedyPolicy::of_team_member(&online, 0),
            policy_stale: false,
            learner: TeamLearner::new(config, online),
            replay: TeamReplay::new(config.replay_capacity, 1),
            rng,
            steps_owed: 0,
            transitions: 0,
        }
    }

    /// The agent's Q-values in `state` and the greedy action (the lowest action wins a
    /// tie, as in [`TeamQNetwork::greedy_actions`]).
    pub fn q_values(&self, state: &[f32; STATE_DIM as usize]) -> ([f32; 6], u8) {
        let q = self.learner.q_values(0, state);
        (q, argmax(&q))
    }

    /// The greedy decision in `state` from the plain-Rust forward pass that
    /// [`crate::evaluate_greedy`] also runs, so a greedy agent node acts exactly as the
    /// in-process evaluator does. Draws nothing from the agent's stream.
    pub fn greedy(&mut self, state: &[f32; STATE_DIM as usize]) -> Decision {
        if self.policy_stale {
            self.policy = GreedyPolicy::of_team_member(self.learner.online(), 0);
            self.policy_stale = false;
        }
        let (action, q_values) = self.policy.act(state);
        Decision {
            q_values,
            action,
            explored: false,
        }
    }

    /// The action in `state` under exploration rate `epsilon` (0 = greedy; the coin is
    /// drawn from the agent's stream either way, as in the trainer).
    pub fn decide(&mut self, state: &[f32; STATE_DIM as usize], epsilon: f64) -> Decision {
        let (q_values, greedy) = self.q_values(state);
        let action = epsilon_greedy(&mut self.rng[0], epsilon, i64::from(greedy)) as u8;
        Decision {
            q_values,
            action,
            explored: action != greedy,
        }
    }

    /// Learns from one transition, as the trainer does: store it, then take the gradient
    /// steps it owes (one per `train_every_steps` transitions, once the memory holds
    /// `learning_starts`). `terminal` is true only at the goal (a step limit bootstraps).
    /// `episode` of `planned_episodes` sets the learning rate.
    pub fn learn(
        &mut self,
        transition: (&[f32; 9], u8, f32, &[f32; 9], bool),
        episode: u64,
        planned_episodes: u32,
    ) {
        let (state, action, reward, next, terminal) = transition;
        self.replay.push(state, &[action], reward, next, terminal);
        self.transitions += 1;
        self.steps_owed += 1;
        let every = u64::from(self.config.train_every_steps.max(1));
        self.learner
            .set_learning_rate(learning_rate(&self.config, episode, planned_episodes));
        while self.steps_owed >= every {
            self.steps_owed -= every;
            if self.replay.len() >= self.config.learning_starts {
                let _loss = self.learner.update(&self.replay, &mut self.rng);
                self.policy_stale = true;
            }
        }
    }

    /// Transitions learned from so far.
    pub fn transitions(&self) -> u64 {
        self.transitions
    }

    /// Gradient steps taken so far.
    pub fn gradient_steps(&self) -> u64 {
        self.learner.gradient_steps()
    }

    /// The online network (a team of one), e.g. to save it.
    pub fn network(&self) -> &TeamQNetwork {
        self.learner.online()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::tiny_config;

    #[test]
    fn a_lone_agent_acts_as_it_does_in_its_team() {
        let config = tiny_config(true);
        let team = TeamQNetwork::new_random(&config, &mut team_rngs(3, 5));
        let mut rng = crate::rng::stream_rng(9, 99);
        for _ in 0..200 {
            let state: [f32; 9] =
                std::array::from_fn(|_| rand::Rng::random_range(&mut rng, -1.0..1.0));
            let team_actions =
                crate::network::reference::LibtorchTeam::of(&team).greedy_actions(&state);
            for (index, &team_action) in team_actions.iter().enumerate() {
                let lone = LoneAgent::from_params(&config, &team.agent_params(index), 0, index);
                let (_, greedy) = lone.q_values(&state);
                assert_eq!(i64::from(greedy), team_action);
                assert_eq!(lone.network().agent_params(0), team.agent_params(index));
            }
        }
        // The fresh agent is the trainer's agent of the same index.
        let fresh = LoneAgent::new_random(&config, 3, 4);
        assert_eq!(fresh.network().agent_params(0), team.agent_params(4));
    }

    #[test]
    fn learning_changes_the_network_only_after_learning_starts() {
        let mut config = tiny_config(true);
        config.learning_starts = 4;
        config.batch_size = 2;
        let mut agent = LoneAgent::new_random(&config, 0, 0);
        let before = agent.network().flat_values();
        let s = [0.5f32; 9];
        for k in 0..3 {
            agent.learn((&s, (k % 6) as u8, 1.0, &s, false), 0, 10);
        }
        assert_eq!(agent.gradient_steps(), 0);
        assert_eq!(agent.network().flat_values(), before);
        agent.learn((&s, 1, 1.0, &s, true), 0, 10);
        assert!(agent.gradient_steps() >= 1);
        assert_ne!(agent.network().flat_values(), before);
        assert_eq!(agent.transitions(), 4);
    }
}
