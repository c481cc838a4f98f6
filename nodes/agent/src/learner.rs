//! Independent deep Q-learning for a stack of teams, one gradient step at a
//! time.
//!
//! A stack holds S members (the teams of S seeds, of one size n), whose S x
//! n networks live in one flat buffer per role (online, target, Adam's
//! moments). [`TeamLearner::update_members`] is the
//! whole algorithm, top to bottom (cleanrl's `dqn.py` in one function):
//! sample, target under `no_grad`, gather, Huber loss, Adam step, target
//! sync. Each agent's update is still its own:
//! - its minibatch comes from its own indices in its own team's memory (see
//!   [`crate::replay`]);
//! - its Q-values and targets come from its own slices of the stacked
//!   online and target networks (see [`crate::network`]);
//! - the loss is the SUM over agents of each agent's MEAN Huber loss, so
//!   the gradient of agent `i`'s parameters is the gradient of agent `i`'s
//!   own loss, never mixed with a teammate's or another seed's;
//! - Adam is elementwise (see [`crate::adam`]), with each member's own step
//!   count and learning rate; there is no gradient clipping, which, taken
//!   over the whole stack, would couple the agents.
//!
//! Members step on their own schedules: an update names the members that
//! take a step, and only those draw minibatches, move their parameters and
//! count a step. The arithmetic is [`crate::kernels`], agent by agent in a
//! fixed order, so a member's result does not depend on which members
//! share its stack, nor on the CPU (tested in [`crate::trainer`] and
//! `tests/train_cli.rs`).

use std::ops::Range;

use rand_chacha::ChaCha8Rng;

use crate::adam::FlatAdam;
use crate::cpu::FlushSubnormals;
use crate::kernels::{self, agent_gradient, LossFn, StackShape, Workspace};
use crate::network::{layer_specs, TeamQNetwork, STATE_DIM};
use crate::replay::{BatchRows, TeamReplay};
use crate::{DqnConfig, TerminalTarget};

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

/// One member's counters and where its parameters sit.
#[derive(Debug, Clone)]
struct Member {
    gradient_steps: u64,
    adam_steps: u64,
    learning_rate: f64,
    /// Its flat ranges, in its own order (see [`TeamQNetwork::member_ranges`]).
    ranges: Vec<Range<usize>>,
}

/// One member's whole learning state, in its own team's flat layout: what
/// its checkpoint saves.
#[derive(Debug, Clone, PartialEq)]
pub struct MemberState {
    /// Online network parameters.
    pub online: Vec<f32>,
    /// Target network parameters.
    pub target: Vec<f32>,
    /// Adam's first moments.
    pub adam_m: Vec<f32>,
    /// Adam's second moments.
    pub adam_v: Vec<f32>,
    /// Adam steps taken.
    pub adam_steps: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
}

/// A member's share of one update: its memory and its agents' generators.
#[derive(Debug)]
pub struct MemberUpdate<'a> {
    /// Which member (0-based).
    pub member: usize,
    /// Its team's replay memory.
    pub replay: &'a TeamReplay,
    /// Its agents' generators, agent 0 first.
    pub rngs: &'a mut [ChaCha8Rng],
}

/// A stack of teams of independent DQN learners: online networks, target
/// networks and Adam state, all stacked on the agent axis.
#[derive(Debug)]
pub struct TeamLearner {
    config: DqnConfig,
    team_size: usize,
    online: TeamQNetwork,
    target: TeamQNetwork,
    adam: FlatAdam,
    members: Vec<Member>,
    rows: BatchRows,
    shape: StackShape,
    workspace: Workspace,
    /// Gradients, in the stack's flat layout; each update overwrites the
    /// places of the agents it steps.
    grads: Vec<f32>,
}

impl TeamLearner {
    /// A learner of one team starting from `online` (the target network
    /// starts as a copy).
    pub fn new(config: &DqnConfig, online: TeamQNetwork) -> Self {
        Self::stacked(config, &[online])
    }

    /// A stack of the teams `members`, all of one size, each starting from
    /// its network (its target network starts as a copy).
    pub fn stacked(config: &DqnConfig, members: &[TeamQNetwork]) -> Self {
        let team_size = members.first().map_or(0, TeamQNetwork::team_size);
        let refs: Vec<&TeamQNetwork> = members.iter().collect();
        let online = TeamQNetwork::stack(config, &refs);
        let target = online.duplicate();
        let adam = FlatAdam::new(online.numel() as usize);
        let members = (0..members.len())
            .map(|m| Member {
                gradient_steps: 0,
                adam_steps: 0,
                learning_rate: config.learning_rate,
                ranges: online.member_ranges(m * team_size, team_size),
            })
            .collect();
        let rows = BatchRows::zeros(online.team_size(), config.batch_size);
        let shape = StackShape::new(
            &layer_specs(config),
            config.hidden_sizes.len(),
            config.dueling,
            online.team_size(),
        );
        let grads = vec![0.0; online.numel() as usize];
        Self {
            config: config.clone(),
            team_size,
            online,
            target,
            adam,
            members,
            rows,
            shape,
            workspace: Workspace::default(),
            grads,
        }
    }

    /// One DQN gradient step for every agent of a one-member learner;
    /// returns each agent's Huber loss before the step. `rngs[i]` is agent
    /// `i`'s generator.
    pub fn update(&mut self, replay: &TeamReplay, rngs: &mut [ChaCha8Rng]) -> Vec<f32> {
        self.update_members(&mut [MemberUpdate {
            member: 0,
            replay,
            rngs,
        }])
    }

    /// One DQN gradient step for every agent of the members in `work`
    /// (distinct members, each with a non-empty memory); the others are not
    /// touched and draw nothing. Returns the Huber loss of each agent of
    /// `work`, in its order, before the step.
    pub fn update_members(&mut self, work: &mut [MemberUpdate<'_>]) -> Vec<f32> {
        let c = &self.config;
        let n = self.team_size;
        // Adam's moments of dead units sit in the subnormal range; flushing
        // them is a third less CPU and the same weights (see crate::cpu).
        let _flush = FlushSubnormals::on_this_thread();

        // ALGO LOGIC: each agent samples its own minibatch from its team's memory.
        for w in work.iter_mut() {
            w.replay.sample_into(w.rngs, &mut self.rows, w.member * n);
            if c.terminal_target == TerminalTarget::Bootstrap {
                self.rows.continue_all(w.member * n..(w.member + 1) * n);
            }
        }

        // Each agent's gradient of its own mean Huber loss against the TD
        // target r + gamma * max_a' Q_target(s', a'), no bootstrap past the
        // goal, from its own online and target networks (crate::kernels).
        let mut losses = Vec::with_capacity(work.len() * n);
        let (online, target) = (self.online.flat_slice(), self.target.flat_slice());
        for w in work.iter() {
            for agent in w.member * n..(w.member + 1) * n {
                losses.push(agent_gradient(
                    &self.shape,
                    online,
                    target,
                    agent,
                    self.rows.agent(agent),
                    c.gamma as f32,
                    LossFn::of(c),
                    &mut self.workspace,
                    &mut self.grads,
                ));
            }
        }

        // Adam step of each stepping member, on its own ranges, and its
        // hard target sync every `target_update_steps` of its steps.
        let sync_every = u64::from(c.target_update_steps);
        for w in work.iter() {
            let member = &mut self.members[w.member];
            member.adam_steps += 1;
            member.gradient_steps += 1;
            self.adam.step_ranges(
                self.online.flat_slice_mut(),
                &self.grads,
                &member.ranges,
                member.adam_steps,
                member.learning_rate,
            );
            if member.gradient_steps.is_multiple_of(sync_every) {
                let online = self.online.flat_slice();
                let target = self.target.flat_slice_mut();
                for range in &member.ranges {
                    target[range.clone()].copy_from_slice(&online[range.clone()]);
                }
            }
        }
        losses
    }

    /// Greedy actions of `member`'s agents for states shared by its team,
    /// `[A][B]` flattened agent-major (the lowest action wins a tie); the
    /// same arithmetic as [`crate::policy::GreedyPolicy`].
    pub fn greedy_actions(&mut self, member: usize, states: &[f32]) -> Vec<i64> {
        let n = self.team_size;
        let mut actions = Vec::with_capacity(n * states.len() / STATE_DIM as usize);
        let params = self.online.flat_slice();
        for agent in member * n..(member + 1) * n {
            kernels::greedy_actions(
                &self.shape,
                params,
                agent,
                states,
                &mut self.workspace,
                &mut actions,
            );
        }
        actions
    }

    /// The Q-values of agent `agent` of the stack in `state`, from the same
    /// forward pass as [`Self::greedy_actions`].
    pub fn q_values(&self, agent: usize, state: &[f32]) -> [f32; 6] {
        kernels::q_values(
            &self.shape,
            self.online.flat_slice(),
            agent,
            state,
            &mut Workspace::default(),
        )
    }

    /// Sets `member`'s Adam learning rate for its following updates (see
    /// [`learning_rate`]).
    pub fn set_member_learning_rate(&mut self, member: usize, learning_rate: f64) {
        self.members[member].learning_rate = learning_rate;
    }

    /// Sets the learning rate of every member.
    pub fn set_learning_rate(&mut self, learning_rate: f64) {
        for member in &mut self.members {
            member.learning_rate = learning_rate;
        }
    }

    /// The online networks of the whole stack (what acts and what is saved).
    pub fn online(&self) -> &TeamQNetwork {
        &self.online
    }

    /// The target networks of the whole stack.
    pub fn target(&self) -> &TeamQNetwork {
        &self.target
    }

    /// Gradient steps taken by member 0 (a one-member learner's count).
    pub fn gradient_steps(&self) -> u64 {
        self.member_gradient_steps(0)
    }

    /// Gradient steps taken by `member`.
    pub fn member_gradient_steps(&self, member: usize) -> u64 {
        self.members.get(member).map_or(0, |m| m.gradient_steps)
    }

    /// Members in the stack.
    pub fn member_count(&self) -> usize {
        self.members.len()
    }

    /// Agents per member.
    pub fn team_size(&self) -> usize {
        self.team_size
    }

    /// The learner's hyperparameters.
    pub fn config(&self) -> &DqnConfig {
        &self.config
    }

    /// `member`'s trained team on its own (not trainable).
    pub fn member_network(&self, member: usize) -> TeamQNetwork {
        let values = gather(self.online.flat_slice(), &self.members[member].ranges);
        TeamQNetwork::from_values(&self.config, self.team_size, &values)
    }

    /// `member`'s whole learning state, for its checkpoint.
    pub fn member_state(&self, member: usize) -> MemberState {
        let m = &self.members[member];
        let (exp_avg, exp_avg_sq) = self.adam.moments();
        MemberState {
            online: gather(self.online.flat_slice(), &m.ranges),
            target: gather(self.target.flat_slice(), &m.ranges),
            adam_m: gather(exp_avg, &m.ranges),
            adam_v: gather(exp_avg_sq, &m.ranges),
            adam_steps: m.adam_steps,
            gradient_steps: m.gradient_steps,
        }
    }

    /// Puts back what `member`'s checkpoint saved. The vectors must have the
    /// team's parameter count (the checkpoint reader checks).
    pub fn restore_member(&mut self, member: usize, state: &MemberState) {
        let m = &mut self.members[member];
        m.adam_steps = state.adam_steps;
        m.gradient_steps = state.gradient_steps;
        scatter(self.online.flat_slice_mut(), &m.ranges, &state.online);
        scatter(self.target.flat_slice_mut(), &m.ranges, &state.target);
        let mut offset = 0;
        for range in &m.ranges {
            let len = range.len();
            self.adam.restore(
                range.clone(),
                &state.adam_m[offset..offset + len],
                &state.adam_v[offset..offset + len],
            );
            offset += len;
        }
    }
}

/// The elements of `ranges`, concatenated.
fn gather(flat: &[f32], ranges: &[Range<usize>]) -> Vec<f32> {
    let mut out = Vec::with_capacity(ranges.iter().map(Range::len).sum());
    for range in ranges {
        out.extend_from_slice(&flat[range.clone()]);
    }
    out
}

/// Writes `values` (concatenated ranges) back into `ranges` of `flat`.
fn scatter(flat: &mut [f32], ranges: &[Range<usize>], values: &[f32]) {
    let mut offset = 0;
    for range in ranges {
        let len = range.len();
        flat[range.clone()].copy_from_slice(&values[offset..offset + len]);
        offset += len;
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

    /// `replay(team, 1.0)` with no transition marked terminal.
    fn replay_without_terminals(team: usize) -> TeamReplay {
        let with = replay(team, 1.0);
        let mut contents = with.contents();
        assert!(
            contents.terminals.contains(&1.0),
            "the memory has terminals"
        );
        contents.terminals.fill(0.0);
        let mut without = TeamReplay::new(64, team);
        without.restore(&contents).expect("same shape");
        without
    }

    fn learner(config: &DqnConfig, seed: u64, team: usize) -> TeamLearner {
        let online = TeamQNetwork::new_random(config, &mut team_rngs(seed, team));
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
        let a_start = TeamQNetwork::new_random(&config, &mut team_rngs(5, 3));
        let mut b_agents: Vec<AgentParams> = (0..3).map(|i| a_start.agent_params(i)).collect();
        b_agents[2] = TeamQNetwork::new_random(&config, &mut team_rngs(77, 3)).agent_params(2);
        let mut a = TeamLearner::new(&config, a_start);
        let mut b = TeamLearner::new(&config, TeamQNetwork::from_agents(&config, &b_agents));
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
        let mut alone =
            TeamLearner::new(&config, TeamQNetwork::from_agents(&config, &alone_params));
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

    /// `terminal_target: bootstrap` learns from an ended episode exactly
    /// what the default learns from one that went on; the default learns
    /// something else.
    #[test]
    fn a_bootstrapping_target_ignores_the_end_of_the_episode() {
        let run = |target: TerminalTarget, memory: &TeamReplay| {
            let mut config = tiny_config(true);
            config.terminal_target = target;
            let mut l = learner(&config, 4, 2);
            let mut rngs = team_rngs(4, 2);
            let losses: Vec<u32> = (0..30)
                .flat_map(|_| l.update(memory, &mut rngs))
                .map(f32::to_bits)
                .collect();
            (losses, l.online().flat_values())
        };
        let (ended, went_on) = (replay(2, 1.0), replay_without_terminals(2));
        let bootstrapped = run(TerminalTarget::Bootstrap, &ended);
        assert_eq!(bootstrapped, run(TerminalTarget::Reward, &went_on));
        assert_ne!(bootstrapped, run(TerminalTarget::Reward, &ended));
    }

    #[test]
    fn the_loss_falls_on_a_fixed_memory() {
        let mut config = tiny_config(true);
        config.target_update_steps = 10_000; // fixed targets: plain regression
        let mut l = learner(&config, 2, 2);
        let memory = replay(2, 1.0);
        let mut rngs = team_rngs(2, 2);
        let mean = |t: Vec<f32>| t.iter().map(|&v| f64::from(v)).sum::<f64>() / t.len() as f64;
        let first: f64 = (0..5).map(|_| mean(l.update(&memory, &mut rngs))).sum();
        for _ in 0..200 {
            let _ = l.update(&memory, &mut rngs);
        }
        let last: f64 = (0..5).map(|_| mean(l.update(&memory, &mut rngs))).sum();
        assert!(last < first, "loss {first} -> {last}");
    }
}
