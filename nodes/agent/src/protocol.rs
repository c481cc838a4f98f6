//! The agent node's side of the lockstep protocol (docs/lockstep.md), without DDS: what
//! one agent does with the states it receives, what it publishes, and when it learns.
//! The node (`node`, feature `ros`) is a short select loop that feeds [`Protocol`] and
//! publishes what it returns.
//!
//! It answers every state that is not the end of an episode with a [`PushChoice`] for
//! that state's episode and step and, when `publish_decisions` is on, an
//! [`AgentDecision`] (Q-values, region, whether it explored, epsilon). In greedy mode it
//! acts on its weights through the frozen policy ([`Policy`]); in train mode it explores
//! and learns online from the state and reward stream with the trainer's algorithm
//! ([`crate::dqn`]): the state it answered and the next state of the same episode make a
//! transition, which it stores, and it takes one gradient step per `train_every_steps`
//! transitions once its memory holds `learning_starts`. When several states wait (the
//! episode's last state arrives with the next episode's first, or it fell behind), it
//! learns from each in order and answers only the newest, so it rejoins at the next step
//! instead of sending late choices.
//!
//! Exploration: `epsilon` is a rate in [0, 1], or -1 for the config's schedule in train
//! mode and 0 in greedy mode. One agent alone is [`Learner`] with one agent, drawing from
//! the stream the trainer gives agent `id` ([`crate::rng::agent_rng`]).

use boxpush_msgs::{AgentDecision, BoxState, PushChoice};

use crate::dqn::{learning_rate, Learner};
use crate::epsilon::epsilon;
use crate::network::{NUM_ACTIONS, STATE_DIM};
use crate::policy::{argmax, Policy};
use crate::DqnConfig;

/// How the agent acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Acts on its network, learns nothing.
    Greedy,
    /// Explores and learns online.
    Train,
}

impl Mode {
    /// The parameter's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Greedy => "greedy",
            Mode::Train => "train",
        }
    }

    /// Parses the parameter's spelling.
    pub fn parse(text: &str) -> Result<Mode, String> {
        match text {
            "greedy" => Ok(Mode::Greedy),
            "train" => Ok(Mode::Train),
            other => Err(format!(
                "mode must be \"greedy\" or \"train\", got {other:?}"
            )),
        }
    }
}

/// The settings `ros2 param set` can change while the node runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// How the agent acts.
    pub mode: Mode,
    /// Exploration rate; -1 for the schedule (see the module docs).
    pub epsilon: f64,
    /// Publish every decision on the debug topic.
    pub publish_decisions: bool,
}

/// `value` if it is a valid `epsilon` setting: a rate in [0, 1], or -1.
pub fn check_epsilon(value: f64) -> Result<f64, String> {
    if value == -1.0 || (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "epsilon must be within [0, 1], or -1 for the schedule; got {value}"
        ))
    }
}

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

/// What to publish in answer to a state.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// The choice, for `/team/push_choice`.
    pub choice: PushChoice,
    /// The decision, for the agent's debug topic, when `publish_decisions` is on.
    pub decision: Option<AgentDecision>,
    /// The choice was drawn at random (exploration).
    pub explored: bool,
}

/// What [`Protocol::on_states`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// The mode, when it changed since the states before (the node logs it).
    pub mode_changed: Option<Mode>,
    /// What to publish; none for the end of an episode.
    pub answer: Option<Answer>,
}

/// What a run of the node did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentRunSummary {
    /// Choices published.
    pub choices: u64,
    /// Of them, drawn at random (exploration).
    pub explored: u64,
    /// States skipped because a newer one was already waiting.
    pub skipped_states: u64,
    /// Transitions learned from.
    pub transitions: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
}

/// The state answered last in train mode and its action: half of the next transition.
#[derive(Debug, Clone)]
struct Pending {
    episode: u32,
    step: u32,
    state: [f32; 9],
    action: u8,
}

/// One agent's protocol state (see the module docs).
#[derive(Debug)]
pub struct Protocol {
    id: u32,
    dqn: DqnConfig,
    planned_episodes: u32,
    learner: Learner,
    /// The frozen policy of the network as it is, rebuilt after learning changed it.
    policy: Policy,
    policy_stale: bool,
    steps_owed: u64,
    transitions: u64,
    pending: Option<Pending>,
    last_mode: Mode,
    choices: u64,
    explored: u64,
    skipped_states: u64,
}

fn to_f32(state: &[f64; 9]) -> [f32; 9] {
    state.map(|v| v as f32)
}

impl Protocol {
    /// Agent `id`, acting with `learner` (one agent), starting in `mode`; `dqn` gives
    /// the epsilon schedule, `planned_episodes` the learning-rate schedule.
    pub fn new(
        id: u32,
        dqn: &DqnConfig,
        planned_episodes: u32,
        mode: Mode,
        learner: Learner,
    ) -> Self {
        Self {
            id,
            dqn: dqn.clone(),
            planned_episodes,
            policy: learner.policy(0),
            policy_stale: false,
            learner,
            steps_owed: 0,
            transitions: 0,
            pending: None,
            last_mode: mode,
            choices: 0,
            explored: 0,
            skipped_states: 0,
        }
    }

    /// Handles the states waiting, oldest first (at least one), under `settings`:
    /// learns from each in train mode, and answers the newest unless it ends an episode.
    pub fn on_states(&mut self, mut waiting: Vec<BoxState>, settings: &Settings) -> Reply {
        let mode_changed = (settings.mode != self.last_mode).then_some(settings.mode);
        self.last_mode = settings.mode;
        let Some(newest) = waiting.pop() else {
            return Reply {
                mode_changed,
                answer: None,
            };
        };
        self.skipped_states += waiting.iter().filter(|s| !s.done).count() as u64;
        for state in waiting.iter().chain(std::iter::once(&newest)) {
            if settings.mode == Mode::Train {
                self.learn_from(state);
            }
        }
        if settings.mode != Mode::Train {
            self.pending = None;
        }
        let answer = (!newest.done).then(|| self.answer(&newest, settings));
        Reply {
            mode_changed,
            answer,
        }
    }

    /// Counts `answer`'s choice as published (DDS took it).
    pub fn published(&mut self, answer: &Answer) {
        self.choices += 1;
        self.explored += u64::from(answer.explored);
    }

    /// What the run did so far.
    pub fn summary(&self) -> AgentRunSummary {
        AgentRunSummary {
            choices: self.choices,
            explored: self.explored,
            skipped_states: self.skipped_states,
            transitions: self.transitions,
            gradient_steps: self.learner.gradient_steps(),
        }
    }

    /// The learner (one agent), e.g. to save its network.
    pub fn learner(&self) -> &Learner {
        &self.learner
    }

    /// The transition from the pending state to `state`, if `state` is the next step of
    /// its episode, learned from.
    fn learn_from(&mut self, state: &BoxState) {
        let Some(p) = self.pending.take() else {
            return;
        };
        if p.episode == state.episode && p.step + 1 == state.step {
            let next = to_f32(&state.state);
            let transition = (
                &p.state,
                p.action,
                state.reward as f32,
                &next,
                state.success,
            );
            self.learn(transition, u64::from(state.episode));
        }
    }

    /// Learns from one transition, as the trainer does: store it, then take the gradient
    /// steps it owes (one per `train_every_steps` transitions, once the memory holds
    /// `learning_starts`). `terminal` is true only at the goal (a step limit bootstraps).
    /// `episode` sets the learning rate.
    fn learn(&mut self, transition: (&[f32; 9], u8, f32, &[f32; 9], bool), episode: u64) {
        let (state, action, reward, next, terminal) = transition;
        self.learner
            .store(0, state, &[action], reward, next, terminal);
        self.transitions += 1;
        self.steps_owed += 1;
        let config = self.learner.config();
        let every = u64::from(config.train_every_steps.max(1));
        let starts = config.learning_starts;
        let rate = learning_rate(config, episode, self.planned_episodes);
        self.learner.set_learning_rate(rate);
        while self.steps_owed >= every {
            self.steps_owed -= every;
            if self.learner.stored(0) >= starts {
                let _loss = self.learner.update(&[0]);
                self.policy_stale = true;
            }
        }
    }

    /// The answer to `state` (not the end of an episode); in train mode, it becomes the
    /// pending half of the next transition.
    fn answer(&mut self, state: &BoxState, settings: &Settings) -> Answer {
        let observation = to_f32(&state.state);
        let rate = match (settings.mode, settings.epsilon) {
            (_, e) if e >= 0.0 => e,
            (Mode::Train, _) => epsilon(&self.dqn, u64::from(state.episode)),
            (Mode::Greedy, _) => 0.0,
        };
        let decision = if settings.mode == Mode::Greedy && rate == 0.0 {
            // The evaluator's forward pass; it draws nothing, so a greedy agent's stream
            // stays where training left it.
            self.greedy(&observation)
        } else {
            self.decide(&observation, rate)
        };
        if settings.mode == Mode::Train {
            self.pending = Some(Pending {
                episode: state.episode,
                step: state.step,
                state: observation,
                action: decision.action,
            });
        }
        let region = decision.action + 1;
        Answer {
            choice: PushChoice {
                agent_id: self.id,
                episode: state.episode,
                step: state.step,
                region,
            },
            decision: settings.publish_decisions.then(|| AgentDecision {
                agent_id: self.id,
                episode: state.episode,
                step: state.step,
                q_values: decision.q_values.map(f64::from),
                region,
                explored: decision.explored,
                epsilon: rate,
            }),
            explored: decision.explored,
        }
    }

    /// The greedy decision in `state` from the frozen policy's forward pass, which
    /// [`crate::evaluate_greedy`] also runs. Draws nothing from the agent's stream.
    fn greedy(&mut self, state: &[f32; STATE_DIM as usize]) -> Decision {
        if self.policy_stale {
            self.policy = self.learner.policy(0);
            self.policy_stale = false;
        }
        let (action, q_values) = self.policy.act(state);
        Decision {
            q_values,
            action,
            explored: false,
        }
    }

    /// The learner's action in `state` at exploration rate `epsilon` (0 = greedy; the
    /// coin is drawn from the agent's stream either way, as in the trainer).
    fn decide(&mut self, state: &[f32; STATE_DIM as usize], epsilon: f64) -> Decision {
        let q_values = self.learner.q_values(0, state);
        let action = self.learner.act(0, state, &[epsilon])[0];
        Decision {
            q_values,
            action,
            explored: action != argmax(&q_values),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::tiny_config;

    fn state(episode: u32, step: u32, done: bool) -> BoxState {
        BoxState {
            episode,
            step,
            state: std::array::from_fn(|j| ((step as usize * 3 + j) % 5) as f64 / 5.0),
            reward: 1.0,
            done,
            ..BoxState::default()
        }
    }

    fn settings(mode: Mode, epsilon: f64, publish_decisions: bool) -> Settings {
        Settings {
            mode,
            epsilon,
            publish_decisions,
        }
    }

    fn agent(mode: Mode, learning_starts: usize) -> Protocol {
        let mut config = tiny_config(true);
        config.learning_starts = learning_starts;
        config.batch_size = 2;
        let learner = Learner::new_random(&config, 0, 1);
        Protocol::new(1, &config, 10, mode, learner)
    }

    #[test]
    fn a_greedy_agent_answers_the_newest_state_with_its_policys_choice() {
        let mut agent = agent(Mode::Greedy, 4);
        let greedy = settings(Mode::Greedy, -1.0, false);
        let policy = agent.learner().policy(0);
        let newest = state(0, 3, false);
        let reply = agent.on_states(
            vec![state(0, 1, false), state(0, 2, false), newest.clone()],
            &greedy,
        );
        assert_eq!(reply.mode_changed, None);
        let answer = reply.answer.expect("an answer");
        let (action, _) = policy.act(&to_f32(&newest.state));
        let expected = PushChoice {
            agent_id: 1,
            episode: 0,
            step: 3,
            region: action + 1,
        };
        assert_eq!(answer.choice, expected);
        assert_eq!((answer.decision.is_none(), answer.explored), (true, false));
        agent.published(&answer);
        let summary = agent.summary();
        assert_eq!(
            (summary.skipped_states, summary.choices, summary.transitions),
            (2, 1, 0)
        );
        // The end of an episode gets no answer.
        assert_eq!(
            agent.on_states(vec![state(0, 4, true)], &greedy).answer,
            None
        );
    }

    #[test]
    fn decisions_are_published_when_asked_and_mode_changes_are_reported_once() {
        let mut agent = agent(Mode::Greedy, 4);
        let train = settings(Mode::Train, 1.0, true);
        let reply = agent.on_states(vec![state(0, 0, false)], &train);
        assert_eq!(reply.mode_changed, Some(Mode::Train));
        let answer = reply.answer.expect("an answer");
        let decision = answer.decision.expect("a decision");
        assert_eq!(
            (decision.region, decision.epsilon),
            (answer.choice.region, 1.0)
        );
        assert_eq!(
            agent
                .on_states(vec![state(0, 1, false)], &train)
                .mode_changed,
            None
        );
    }

    #[test]
    fn a_training_agent_learns_from_consecutive_steps_once_learning_starts() {
        let mut agent = agent(Mode::Train, 4);
        let train = settings(Mode::Train, -1.0, false);
        let before = agent.learner().online().flat_values();
        for step in 0..4 {
            assert!(agent
                .on_states(vec![state(0, step, false)], &train)
                .answer
                .is_some());
        }
        assert_eq!(agent.summary().transitions, 3);
        assert_eq!(agent.summary().gradient_steps, 0);
        assert_eq!(agent.learner().online().flat_values(), before);
        // The episode's end and the next episode's start arrive together: one more
        // transition (the end), none across the episodes.
        let reply = agent.on_states(vec![state(0, 4, true), state(1, 0, false)], &train);
        assert!(reply.answer.is_some());
        assert_eq!(agent.summary().transitions, 4);
        assert!(agent.summary().gradient_steps >= 1);
        assert_ne!(agent.learner().online().flat_values(), before);
        // A gap (a lost state) makes no transition.
        let _ = agent.on_states(vec![state(1, 2, false)], &train);
        assert_eq!(agent.summary().transitions, 4);
        // Greedy mode forgets the pending state.
        let _ = agent.on_states(
            vec![state(1, 3, false)],
            &settings(Mode::Greedy, -1.0, false),
        );
        let _ = agent.on_states(vec![state(1, 4, false)], &train);
        assert_eq!(agent.summary().transitions, 4);
    }
}
