//! The team's replay memories.
//!
//! Every agent has its own replay memory of `(state, action, reward,
//! next state, terminal)` transitions, oldest overwritten first. Because the
//! agents share the state, the team reward and the episode, their memories
//! differ only in the action column: agent `i`'s memory is row `k` of the
//! shared columns (state, reward, next state, terminal) with agent `i`'s
//! own action in row `k`. This struct stores the shared columns once and
//! one action column per agent. What keeps the memories independent is
//! the sampling: each agent draws its OWN minibatch indices with its OWN
//! generator, so two agents learn from different transitions in the same
//! update, exactly as if each held a private copy.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
#[cfg(test)]
use tch::Tensor;

use crate::network::STATE_DIM;

const STATE: usize = STATE_DIM as usize;

/// A minibatch for the whole team as libtorch tensors, agent-major: row `i`
/// is agent `i`'s own sample (for the tests' libtorch reference).
#[cfg(test)]
#[derive(Debug)]
pub struct TeamBatch {
    /// `[A, B, 9]` states.
    pub states: Tensor,
    /// `[A, B]` the agent's own actions (region indices), i64.
    pub actions: Tensor,
    /// `[A, B]` team rewards.
    pub rewards: Tensor,
    /// `[A, B]` next states, `[A, B, 9]`.
    pub next_states: Tensor,
    /// `[A, B]` 0.0 where the transition ended the episode at the goal (no
    /// bootstrap), 1.0 otherwise (the step limit only truncates).
    pub continues: Tensor,
}

/// Minibatch rows of a whole stack of agents, agent-major, as plain
/// buffers: what [`TeamReplay::sample_into`] fills and the kernels read.
/// Rows of an agent that draws nothing this step stay as they are: the
/// learner ignores that agent's gradients.
#[derive(Debug, Clone)]
pub struct BatchRows {
    batch_size: usize,
    states: Vec<f32>,
    next_states: Vec<f32>,
    rewards: Vec<f32>,
    continues: Vec<f32>,
    actions: Vec<i64>,
}

impl BatchRows {
    /// Zero rows for `agents` agents of `batch_size` samples each.
    pub fn zeros(agents: usize, batch_size: usize) -> Self {
        let rows = agents * batch_size;
        Self {
            batch_size,
            states: vec![0.0; rows * STATE],
            next_states: vec![0.0; rows * STATE],
            rewards: vec![0.0; rows],
            continues: vec![0.0; rows],
            actions: vec![0; rows],
        }
    }

    /// Marks every row of the agents `agents` as one the target bootstraps
    /// from, ended episode or not (`TerminalTarget::Bootstrap`).
    pub fn continue_all(&mut self, agents: std::ops::Range<usize>) {
        let b = self.batch_size;
        self.continues[agents.start * b..agents.end * b].fill(1.0);
    }

    /// Agent `agent`'s rows.
    pub fn agent(&self, agent: usize) -> crate::kernels::AgentBatch<'_> {
        let b = self.batch_size;
        let (lo, hi) = (agent * b, (agent + 1) * b);
        crate::kernels::AgentBatch {
            states: &self.states[lo * STATE..hi * STATE],
            next_states: &self.next_states[lo * STATE..hi * STATE],
            actions: &self.actions[lo..hi],
            rewards: &self.rewards[lo..hi],
            continues: &self.continues[lo..hi],
        }
    }

    /// The rows of agents `first .. first + agents` as tensors.
    #[cfg(test)]
    pub fn to_batch(&self, first: usize, agents: usize) -> TeamBatch {
        let b = self.batch_size;
        let (lo, hi) = (first * b, (first + agents) * b);
        let (a, bt) = (agents as i64, b as i64);
        TeamBatch {
            states: Tensor::from_slice(&self.states[lo * STATE..hi * STATE])
                .view([a, bt, STATE_DIM]),
            actions: Tensor::from_slice(&self.actions[lo..hi]).view([a, bt]),
            rewards: Tensor::from_slice(&self.rewards[lo..hi]).view([a, bt]),
            next_states: Tensor::from_slice(&self.next_states[lo * STATE..hi * STATE])
                .view([a, bt, STATE_DIM]),
            continues: Tensor::from_slice(&self.continues[lo..hi]).view([a, bt]),
        }
    }
}

/// The replay memories of a team (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TeamReplay {
    capacity: usize,
    team_size: usize,
    len: usize,
    /// Row the next transition is written to.
    next: usize,
    states: Vec<f32>,
    next_states: Vec<f32>,
    rewards: Vec<f32>,
    /// 1.0 for terminal transitions.
    terminals: Vec<f32>,
    /// `[capacity, A]`: row `k` holds every agent's action of transition `k`.
    actions: Vec<u8>,
}

/// The raw rows of a replay memory, oldest-independent storage order, for a
/// checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayContents {
    /// Transitions held.
    pub len: usize,
    /// Row the next transition goes to.
    pub next: usize,
    /// `[len, 9]` states.
    pub states: Vec<f32>,
    /// `[len, 9]` next states.
    pub next_states: Vec<f32>,
    /// `[len]` rewards.
    pub rewards: Vec<f32>,
    /// `[len]` terminal flags (1.0 terminal).
    pub terminals: Vec<f32>,
    /// `[len, A]` actions.
    pub actions: Vec<u8>,
}

impl TeamReplay {
    /// Empty memories of `capacity` transitions for `team_size` agents.
    pub fn new(capacity: usize, team_size: usize) -> Self {
        Self {
            capacity,
            team_size,
            len: 0,
            next: 0,
            states: vec![0.0; capacity * STATE],
            next_states: vec![0.0; capacity * STATE],
            rewards: vec![0.0; capacity],
            terminals: vec![0.0; capacity],
            actions: vec![0; capacity * team_size],
        }
    }

    /// Transitions held (the same for every agent).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores one team transition: `actions[i]` is agent `i`'s action.
    pub fn push(
        &mut self,
        state: &[f32],
        actions: &[u8],
        reward: f32,
        next_state: &[f32],
        terminal: bool,
    ) {
        let k = self.next;
        self.states[k * STATE..(k + 1) * STATE].copy_from_slice(state);
        self.next_states[k * STATE..(k + 1) * STATE].copy_from_slice(next_state);
        self.rewards[k] = reward;
        self.terminals[k] = if terminal { 1.0 } else { 0.0 };
        self.actions[k * self.team_size..(k + 1) * self.team_size].copy_from_slice(actions);
        self.next = (k + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// One minibatch per agent, agent `i` sampling with `rngs[i]`, as tensors.
    /// Needs a non-empty memory.
    #[cfg(test)]
    pub fn sample(&self, rngs: &mut [ChaCha8Rng], batch_size: usize) -> TeamBatch {
        let mut rows = BatchRows::zeros(rngs.len(), batch_size);
        self.sample_into(rngs, &mut rows, 0);
        rows.to_batch(0, rngs.len())
    }

    /// Writes agent `i`'s minibatch, drawn with `rngs[i]`, into rows of
    /// agent `first_agent + i` of `rows` (a stack's buffer). Needs a
    /// non-empty memory.
    pub fn sample_into(&self, rngs: &mut [ChaCha8Rng], rows: &mut BatchRows, first_agent: usize) {
        let b = rows.batch_size;
        for (i, rng) in rngs.iter_mut().enumerate() {
            let agent = first_agent + i;
            for j in 0..b {
                // Uniform, with replacement, from the agent's own generator.
                let k = rng.random_range(0..self.len);
                let row = agent * b + j;
                rows.states[row * STATE..(row + 1) * STATE]
                    .copy_from_slice(&self.states[k * STATE..(k + 1) * STATE]);
                rows.next_states[row * STATE..(row + 1) * STATE]
                    .copy_from_slice(&self.next_states[k * STATE..(k + 1) * STATE]);
                rows.rewards[row] = self.rewards[k];
                rows.continues[row] = 1.0 - self.terminals[k];
                rows.actions[row] = i64::from(self.actions[k * self.team_size + i]);
            }
        }
    }

    /// The stored rows, for a checkpoint.
    pub fn contents(&self) -> ReplayContents {
        let n = self.len;
        ReplayContents {
            len: n,
            next: self.next,
            states: self.states[..n * STATE].to_vec(),
            next_states: self.next_states[..n * STATE].to_vec(),
            rewards: self.rewards[..n].to_vec(),
            terminals: self.terminals[..n].to_vec(),
            actions: self.actions[..n * self.team_size].to_vec(),
        }
    }

    /// Refills the memories from a checkpoint's rows. Returns a reason when
    /// they do not fit this memory's capacity and team.
    pub fn restore(&mut self, contents: &ReplayContents) -> Result<(), String> {
        let n = contents.len;
        let fits = n <= self.capacity
            && contents.next < self.capacity.max(1)
            && (n == self.capacity || contents.next == n % self.capacity.max(1))
            && contents.states.len() == n * STATE
            && contents.next_states.len() == n * STATE
            && contents.rewards.len() == n
            && contents.terminals.len() == n
            && contents.actions.len() == n * self.team_size;
        if !fits {
            return Err(format!(
                "its replay memory ({n} transitions, next row {}) does not fit a memory of \
                 {} transitions for {} agents",
                contents.next, self.capacity, self.team_size
            ));
        }
        self.len = n;
        self.next = contents.next;
        self.states[..n * STATE].copy_from_slice(&contents.states);
        self.next_states[..n * STATE].copy_from_slice(&contents.next_states);
        self.rewards[..n].copy_from_slice(&contents.rewards);
        self.terminals[..n].copy_from_slice(&contents.terminals);
        self.actions[..n * self.team_size].copy_from_slice(&contents.actions);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::team_rngs;

    fn filled(capacity: usize, pushes: usize) -> TeamReplay {
        let mut replay = TeamReplay::new(capacity, 2);
        for k in 0..pushes {
            let s = [k as f32; STATE];
            let t = [k as f32 + 0.5; STATE];
            replay.push(
                &s,
                &[(k % 6) as u8, ((k + 1) % 6) as u8],
                k as f32,
                &t,
                k.is_multiple_of(3),
            );
        }
        replay
    }

    #[test]
    fn the_oldest_transitions_are_overwritten() {
        let replay = filled(4, 6);
        assert_eq!(replay.len(), 4);
        let rewards = replay.contents().rewards;
        // Rows 0 and 1 were rewritten by transitions 4 and 5.
        assert_eq!(rewards, vec![4.0, 5.0, 2.0, 3.0]);
    }

    #[test]
    fn each_agent_samples_its_own_rows_and_sees_its_own_action() {
        let replay = filled(50, 50);
        let mut rngs = team_rngs(0, 2);
        let batch = replay.sample(&mut rngs, 16);
        let rewards = Vec::<f32>::try_from(&batch.rewards.view([-1])).expect("rewards");
        let actions = Vec::<i64>::try_from(&batch.actions.view([-1])).expect("actions");
        let continues = Vec::<f32>::try_from(&batch.continues.view([-1])).expect("continues");
        let states = Vec::<f32>::try_from(&batch.states.view([-1])).expect("states");
        assert_ne!(
            rewards[..16],
            rewards[16..],
            "both agents drew the same rows"
        );
        for (row, &reward) in rewards.iter().enumerate() {
            let k = reward as usize;
            let agent = row / 16;
            assert_eq!(actions[row], ((k + agent) % 6) as i64, "row {row}");
            assert_eq!(continues[row], if k.is_multiple_of(3) { 0.0 } else { 1.0 });
            assert_eq!(states[row * STATE], k as f32);
        }
    }

    #[test]
    fn contents_restore_an_identical_memory() {
        for pushes in [0, 3, 7] {
            let replay = filled(5, pushes);
            let mut again = TeamReplay::new(5, 2);
            again.restore(&replay.contents()).expect("fits");
            assert_eq!(replay, again, "{pushes} pushes");
        }
        let too_big = filled(5, 5).contents();
        assert!(TeamReplay::new(4, 2).restore(&too_big).is_err());
    }
}
