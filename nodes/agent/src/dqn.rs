//! Deep Q-learning, top to bottom, in the order of CleanRL's `dqn.py`.
//!
//! 1. **Hyperparameters**: [`DqnConfig`] (the config's `agent` section: network,
//!    discount, learning rate, ε schedule, replay, minibatch, target sync; every field
//!    documented there) and [`crate::TrainerParams`] (the run's length and layout).
//! 2. **Act** ([`Learner::act`]): each agent takes the greedy action of its online
//!    network or, with probability ε ([`crate::epsilon`]'s schedule), a uniformly random
//!    one, drawing the coin and the action from its own generator.
//! 3. **Store** ([`Learner::store`]): the transition goes to the replay memory
//!    ([`crate::replay`]).
//! 4. **Update** ([`Learner::update`]): each agent samples its own minibatch, takes the
//!    TD target `r + gamma * max_a' Q_target(s', a')` (no bootstrap past the goal) with
//!    no gradient through it, its loss at the action taken (Huber by default, see
//!    [`crate::TdLoss`]), and one Adam step ([`crate::adam`]), with no gradient clipping.
//! 5. **Sync the target**: every `target_update_steps` of an agent's gradient steps its
//!    target network becomes a copy of its online one.
//!
//! The agent's brain has two names: the **learner**, [`Learner`] (online and target
//! networks, replay memory, Adam, the agents' generators: everything that trains), and
//! the **frozen policy**, [`Policy`] (a trained agent's greedy forward pass; it explores
//! and learns nothing). Two loops drive the learner through the steps above: the
//! in-process trainer ([`crate::trainer`], E worlds per seed side by side) and the agent
//! node ([`crate::protocol`], one agent, one state at a time).
//!
//! # Optimisations of the loop above
//!
//! Neither changes what an agent learns; each has its equivalence tests beside it.
//!
//! - **Stacking agents.** Every agent is an independent learner (paper, Sec. 3): it owns
//!   its networks, memory, exploration and optimiser, and shares no parameters. One
//!   [`Learner`] nevertheless holds N agents (a team, or the teams of S seeds, each a
//!   *member*) with their networks stacked on an agent axis in one flat buffer per role
//!   ([`crate::network::TeamWeights`]), so that one pass of the kernels
//!   ([`crate::kernels`]) serves all. What keeps them apart: each agent's minibatch comes
//!   from its own indices, drawn with its own generator, in its team's memory (see
//!   [`crate::replay`]); its Q-values and targets come from its own slices of the stacked
//!   networks; the loss is the sum over agents of each agent's mean loss, so agent `i`'s
//!   gradient is that of its own loss; Adam is elementwise, with each member's own step
//!   count and learning rate. Members step on their own schedules: an update names the
//!   members that take a step, and only those draw and move. Equivalence tests: in
//!   `stacking_tests` (`a_stacked_agent_learns_what_it_would_learn_alone`,
//!   `an_update_of_one_agent_never_changes_another`), the trainer's
//!   `a_seed_learns_the_same_bits_whichever_seeds_share_its_stack`, and the kernels'
//!   gradients against libtorch autograd (`kernels::tests::the_gradient_is_autograds`).
//! - **The plain-Rust greedy pass.** [`Policy`] ([`crate::policy`]) is the forward pass of
//!   one frozen agent without the stack's buffers, for the evaluator and greedy agent
//!   nodes; its equivalence tests, beside it, hold it to the kernels bit for bit and to
//!   libtorch to rounding.

use std::ops::Range;

use rand_chacha::ChaCha8Rng;

use crate::adam::FlatAdam;
use crate::cpu::FlushSubnormals;
use crate::epsilon::epsilon_greedy;
use crate::kernels::{self, agent_gradient, LossFn, StackShape, Workspace};
use crate::network::{layer_specs, AgentParams, TeamWeights, NUM_ACTIONS, STATE_DIM};
use crate::policy::{argmax, Policy};
use crate::replay::{BatchRows, TeamReplay};
use crate::rng::agent_rng;
use crate::{DqnConfig, TerminalTarget};

const ACTIONS: usize = NUM_ACTIONS as usize;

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

/// One member's memory, generators, counters and where its parameters sit.
#[derive(Debug)]
struct Member {
    /// Its team's replay memory.
    replay: TeamReplay,
    /// Its agents' generators, agent 0 first: exploration and minibatch indices.
    rngs: Vec<ChaCha8Rng>,
    gradient_steps: u64,
    adam_steps: u64,
    learning_rate: f64,
    /// Its flat ranges, in its own order (see [`TeamWeights::member_ranges`]).
    ranges: Vec<Range<usize>>,
}

/// One member's networks and optimiser state, in its own team's flat layout: with its
/// memory and generators, what its checkpoint saves.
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

/// The learner: independent DQN agents (one, a team, or a stack of teams) with their
/// online and target networks, replay memories, Adam state and generators (see the
/// module docs).
#[derive(Debug)]
pub struct Learner {
    config: DqnConfig,
    team_size: usize,
    online: TeamWeights,
    target: TeamWeights,
    adam: FlatAdam,
    members: Vec<Member>,
    rows: BatchRows,
    shape: StackShape,
    workspace: Workspace,
    /// Gradients, in the stack's flat layout; each update overwrites the
    /// places of the agents it steps.
    grads: Vec<f32>,
}

impl Learner {
    /// Agent `index` of a run seeded `seed`, alone, with freshly initialised weights:
    /// the trainer's agent `index`, drawing from the same stream ([`agent_rng`]).
    pub fn new_random(config: &DqnConfig, seed: u64, index: usize) -> Self {
        let mut rngs = vec![agent_rng(seed, index)];
        let online = TeamWeights::new_random(config, &mut rngs);
        Self::new(config, online, rngs)
    }

    /// Agent `index` alone, starting from trained `params` (e.g. from
    /// [`crate::weights::load_agent`]); exploration and minibatches draw from the agent's
    /// stream of `seed`.
    pub fn from_params(config: &DqnConfig, params: &AgentParams, seed: u64, index: usize) -> Self {
        let online = TeamWeights::from_agents(config, std::slice::from_ref(params));
        Self::new(config, online, vec![agent_rng(seed, index)])
    }

    /// A learner of one team starting from `online` (the target network starts as a
    /// copy), agent `i` drawing from `rngs[i]`.
    pub fn new(config: &DqnConfig, online: TeamWeights, rngs: Vec<ChaCha8Rng>) -> Self {
        Self::stacked(config, vec![(online, rngs)])
    }

    /// A stack of the teams `members`, all of one size, each starting from its weights
    /// (its target network starts as a copy) with an empty memory, agent `i` of a member
    /// drawing from that member's `rngs[i]`.
    pub fn stacked(config: &DqnConfig, members: Vec<(TeamWeights, Vec<ChaCha8Rng>)>) -> Self {
        let team_size = members.first().map_or(0, |(w, _)| w.team_size());
        let refs: Vec<&TeamWeights> = members.iter().map(|(w, _)| w).collect();
        let online = TeamWeights::stack(config, &refs);
        let target = online.duplicate();
        let adam = FlatAdam::new(online.numel() as usize, config.adam);
        let members = members
            .into_iter()
            .enumerate()
            .map(|(m, (_, rngs))| Member {
                replay: TeamReplay::new(config.replay_capacity, team_size),
                rngs,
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
}

/// Act: ε-greedy on the online network.
impl Learner {
    /// The actions of `member`'s agents in `states` (one state per world, `[W][9]`
    /// flattened), world `j` exploring at rate `epsilons[j]`: `[W][A]` flattened,
    /// world-major. Each agent draws its coin (and, exploring, its action) from its own
    /// generator, world by world.
    pub fn act(&mut self, member: usize, states: &[f32], epsilons: &[f64]) -> Vec<u8> {
        let greedy = self.greedy_actions(member, states);
        let (width, n) = (epsilons.len(), self.team_size);
        let mut actions = vec![0u8; width * n];
        for (j, &epsilon) in epsilons.iter().enumerate() {
            for (agent, rng) in self.members[member].rngs.iter_mut().enumerate() {
                actions[j * n + agent] =
                    epsilon_greedy(rng, epsilon, greedy[agent * width + j]) as u8;
            }
        }
        actions
    }

    /// Greedy actions of `member`'s agents for states shared by its team,
    /// `[A][W]` flattened agent-major (the lowest action wins a tie).
    fn greedy_actions(&mut self, member: usize, states: &[f32]) -> Vec<i64> {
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

    /// The Q-values of agent `agent` of the stack in `state`, from the same forward
    /// pass as [`Self::act`].
    pub fn q_values(&self, agent: usize, state: &[f32]) -> [f32; ACTIONS] {
        kernels::q_values(
            &self.shape,
            self.online.flat_slice(),
            agent,
            state,
            &mut Workspace::default(),
        )
    }

    /// Agent `agent`'s greedy action in `state` (the lowest action wins a tie).
    pub fn greedy_action(&self, agent: usize, state: &[f32]) -> u8 {
        argmax(&self.q_values(agent, state))
    }

    /// Agent `agent`'s online network as it is now, frozen.
    pub fn policy(&self, agent: usize) -> Policy {
        Policy::of_team_member(&self.online, agent)
    }
}

/// Store: one team transition into the member's replay memory.
impl Learner {
    /// Stores a transition of `member`'s team: `actions[i]` is agent `i`'s action;
    /// `terminal` is true only at the goal (a step limit truncates and bootstraps).
    pub fn store(
        &mut self,
        member: usize,
        state: &[f32],
        actions: &[u8],
        reward: f32,
        next_state: &[f32],
        terminal: bool,
    ) {
        self.members[member]
            .replay
            .push(state, actions, reward, next_state, terminal);
    }

    /// Transitions `member`'s memory holds.
    pub fn stored(&self, member: usize) -> usize {
        self.members[member].replay.len()
    }
}

/// Update: one gradient step of each agent of the members named; then sync the target.
impl Learner {
    /// One DQN gradient step for every agent of `members` (distinct, each with a
    /// non-empty memory); the others are not touched and draw nothing. Returns the loss
    /// of each agent of `members`, in its order, before the step.
    pub fn update(&mut self, members: &[usize]) -> Vec<f32> {
        // Adam's moments of dead units sit in the subnormal range; flushing
        // them is a third less CPU and the same weights (see crate::cpu).
        let _flush = FlushSubnormals::on_this_thread();
        for &member in members {
            self.sample(member);
        }
        let losses = self.gradients(members);
        let sync_every = u64::from(self.config.target_update_steps);
        for &member in members {
            self.adam_step(member);
            if self.members[member]
                .gradient_steps
                .is_multiple_of(sync_every)
            {
                self.sync_target(member);
            }
        }
        losses
    }

    /// Each agent of `member` samples its own minibatch from its team's memory.
    fn sample(&mut self, member: usize) {
        let n = self.team_size;
        let m = &mut self.members[member];
        m.replay
            .sample_into(&mut m.rngs, &mut self.rows, member * n);
        if self.config.terminal_target == TerminalTarget::Bootstrap {
            self.rows.continue_all(member * n..(member + 1) * n);
        }
    }

    /// Each agent's gradient of its own mean loss against the TD target
    /// `r + gamma * max_a' Q_target(s', a')`, no bootstrap past the goal, from its own
    /// online and target networks ([`crate::kernels`]); returns the losses.
    fn gradients(&mut self, members: &[usize]) -> Vec<f32> {
        let n = self.team_size;
        let mut losses = Vec::with_capacity(members.len() * n);
        let (online, target) = (self.online.flat_slice(), self.target.flat_slice());
        for &member in members {
            for agent in member * n..(member + 1) * n {
                losses.push(agent_gradient(
                    &self.shape,
                    online,
                    target,
                    agent,
                    self.rows.agent(agent),
                    self.config.gamma as f32,
                    LossFn::of(&self.config),
                    &mut self.workspace,
                    &mut self.grads,
                ));
            }
        }
        losses
    }

    /// Adam step of `member` on its own ranges, with its own step count and rate.
    fn adam_step(&mut self, member: usize) {
        let m = &mut self.members[member];
        m.adam_steps += 1;
        m.gradient_steps += 1;
        self.adam.step_ranges(
            self.online.flat_slice_mut(),
            &self.grads,
            &m.ranges,
            m.adam_steps,
            m.learning_rate,
        );
    }

    /// Sync the target: `member`'s target networks become copies of its online ones.
    fn sync_target(&mut self, member: usize) {
        let online = self.online.flat_slice();
        let target = self.target.flat_slice_mut();
        for range in &self.members[member].ranges {
            target[range.clone()].copy_from_slice(&online[range.clone()]);
        }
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
}

/// What the learner holds, for saving, checkpoints and the tests.
impl Learner {
    /// The online networks of the whole stack (what acts and what is saved).
    pub fn online(&self) -> &TeamWeights {
        &self.online
    }

    /// The target networks of the whole stack.
    pub fn target(&self) -> &TeamWeights {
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

    /// `member`'s replay memory.
    pub fn replay(&self, member: usize) -> &TeamReplay {
        &self.members[member].replay
    }

    /// `member`'s replay memory, to refill (a checkpoint's restore, a benchmark).
    pub fn replay_mut(&mut self, member: usize) -> &mut TeamReplay {
        &mut self.members[member].replay
    }

    /// `member`'s agents' generators, agent 0 first.
    pub fn rngs(&self, member: usize) -> &[ChaCha8Rng] {
        &self.members[member].rngs
    }

    /// `member`'s agents' generators, to reposition (a checkpoint's restore).
    pub fn rngs_mut(&mut self, member: usize) -> &mut [ChaCha8Rng] {
        &mut self.members[member].rngs
    }

    /// `member`'s trained team on its own (not trainable).
    pub fn member_network(&self, member: usize) -> TeamWeights {
        let values = gather(self.online.flat_slice(), &self.members[member].ranges);
        TeamWeights::from_values(&self.config, self.team_size, &values)
    }

    /// `member`'s networks and optimiser state, for its checkpoint.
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

    /// Puts back what `member`'s checkpoint saved of its networks and optimiser. The
    /// vectors must have the team's parameter count (the checkpoint reader checks).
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

/// Test helpers shared by the loop's tests and the stacking tests.
#[cfg(test)]
mod test_memories {
    use crate::network::STATE_DIM;
    use crate::replay::TeamReplay;

    pub const S: usize = STATE_DIM as usize;

    /// A memory of 40 varied transitions for `team` agents; agent 2's
    /// actions are shifted by `shift2`.
    pub fn replay_with(team: usize, reward_scale: f32, shift2: usize) -> TeamReplay {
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

    pub fn replay(team: usize, reward_scale: f32) -> TeamReplay {
        replay_with(team, reward_scale, 0)
    }
}

/// The first optimisation's equivalence: agents stacked on one axis learn what each
/// would learn alone.
#[cfg(test)]
pub(crate) mod stacking_tests {
    use super::test_memories::{replay, replay_with, S};
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::tiny_config;

    /// A learner of `weights` whose agents draw from `rngs` and learn from `memory`.
    fn learner_on(
        config: &DqnConfig,
        weights: TeamWeights,
        rngs: Vec<ChaCha8Rng>,
        memory: &TeamReplay,
    ) -> Learner {
        let mut learner = Learner::new(config, weights, rngs);
        *learner.replay_mut(0) = memory.clone();
        learner
    }

    fn params(learner: &Learner, agent: usize) -> AgentParams {
        learner.online().agent_params(agent)
    }

    #[test]
    fn an_update_of_one_agent_never_changes_another() {
        // Two identical teams. In the second, agent 2 differs three ways:
        // other initial weights, other actions in its memory, other
        // minibatch indices. After several updates agents 0 and 1 are bit
        // for bit those of the first team, and agent 2 is not.
        let config = tiny_config(true);
        let a_start = TeamWeights::new_random(&config, &mut team_rngs(5, 3));
        let mut b_agents: Vec<AgentParams> = (0..3).map(|i| a_start.agent_params(i)).collect();
        b_agents[2] = TeamWeights::new_random(&config, &mut team_rngs(77, 3)).agent_params(2);
        let mut rngs_b = team_rngs(5, 3);
        rngs_b[2] = agent_rng(99, 2);
        let mut a = learner_on(&config, a_start, team_rngs(5, 3), &replay(3, 1.0));
        let b_start = TeamWeights::from_agents(&config, &b_agents);
        let mut b = learner_on(&config, b_start, rngs_b, &replay_with(3, 1.0, 3));
        for _ in 0..15 {
            let _ = a.update(&[0]);
            let _ = b.update(&[0]);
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
        let shared = replay(3, 1.0);
        let start = TeamWeights::new_random(&config, &mut team_rngs(8, 3));
        let alone_start = TeamWeights::from_agents(&config, &[start.agent_params(1)]);
        let mut team = learner_on(&config, start, team_rngs(8, 3), &shared);
        // Agent 1's memory, alone: the shared rows with agent 1's actions.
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
        let mut alone = learner_on(&config, alone_start, vec![agent_rng(8, 1)], &own);
        for _ in 0..12 {
            let _ = team.update(&[0]);
            let _ = alone.update(&[0]);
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
    fn an_agent_alone_acts_as_it_does_in_its_team() {
        let config = tiny_config(true);
        let team = TeamWeights::new_random(&config, &mut team_rngs(3, 5));
        let mut rng = crate::rng::stream_rng(9, 99);
        for _ in 0..200 {
            let state: [f32; 9] =
                std::array::from_fn(|_| rand::Rng::random_range(&mut rng, -1.0..1.0));
            let team_actions =
                crate::network::reference::LibtorchTeam::of(&team).greedy_actions(&state);
            for (index, &team_action) in team_actions.iter().enumerate() {
                let alone = Learner::from_params(&config, &team.agent_params(index), 0, index);
                assert_eq!(i64::from(alone.greedy_action(0, &state)), team_action);
                assert_eq!(alone.online().agent_params(0), team.agent_params(index));
            }
        }
        // The fresh agent is the trainer's agent of the same index.
        let fresh = Learner::new_random(&config, 3, 4);
        assert_eq!(fresh.online().agent_params(0), team.agent_params(4));
    }
}

#[cfg(test)]
mod tests {
    use super::test_memories::replay;
    use super::*;
    use crate::rng::team_rngs;
    use crate::test_support::tiny_config;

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

    /// A fresh team of `team` seeded `seed` learning from `memory`; its agents draw
    /// from fresh copies of the streams its weights were drawn from.
    fn learner(config: &DqnConfig, seed: u64, team: usize, memory: &TeamReplay) -> Learner {
        let online = TeamWeights::new_random(config, &mut team_rngs(seed, team));
        let mut learner = Learner::new(config, online, team_rngs(seed, team));
        *learner.replay_mut(0) = memory.clone();
        learner
    }

    #[test]
    fn acting_explores_at_rate_epsilon_with_each_agents_own_generator() {
        let config = tiny_config(true);
        let mut l = learner(&config, 1, 2, &replay(2, 1.0));
        let states: Vec<f32> = (0..3 * 9).map(|k| (k % 7) as f32 / 7.0).collect();
        let greedy: Vec<u8> = (0..3)
            .flat_map(|j| [0, 1].map(|a| l.greedy_action(a, &states[j * 9..(j + 1) * 9])))
            .collect();
        let draws_before: Vec<u128> = l.rngs(0).iter().map(|r| r.get_word_pos()).collect();
        assert_eq!(l.act(0, &states, &[0.0; 3]), greedy);
        let draws_after: Vec<u128> = l.rngs(0).iter().map(|r| r.get_word_pos()).collect();
        assert_ne!(
            draws_before, draws_after,
            "the coin is drawn even at epsilon 0"
        );
        let random: Vec<u8> = (0..50).flat_map(|_| l.act(0, &states, &[1.0; 3])).collect();
        assert!((0..6).all(|a| random.contains(&a)), "{random:?}");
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
        let mut l = learner(&config, 1, 2, &replay(2, 1.0));
        let initial = l.target().flat_values();
        let _ = l.update(&[0]);
        let _ = l.update(&[0]);
        assert_eq!(l.target().flat_values(), initial);
        let _ = l.update(&[0]);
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
            let mut l = learner(&config, 4, 2, memory);
            let losses: Vec<u32> = (0..30)
                .flat_map(|_| l.update(&[0]))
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
        let mut l = learner(&config, 2, 2, &replay(2, 1.0));
        let mean = |t: Vec<f32>| t.iter().map(|&v| f64::from(v)).sum::<f64>() / t.len() as f64;
        let first: f64 = (0..5).map(|_| mean(l.update(&[0]))).sum();
        for _ in 0..200 {
            let _ = l.update(&[0]);
        }
        let last: f64 = (0..5).map(|_| mean(l.update(&[0]))).sum();
        assert!(last < first, "loss {first} -> {last}");
    }
}
