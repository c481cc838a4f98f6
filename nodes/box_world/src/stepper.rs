//! The box_world node's body without DDS: [`WorldStepper`] runs episodes of a [`BoxWorld`]
//! in lockstep with a team (docs/lockstep.md) and says, at each turn, what to publish. The
//! node (`node`, with the `ros` feature) is a select loop around it that reads the
//! choices and reset requests, waits out the choice timeout and publishes; tested here
//! without DDS.
//!
//! An episode: [`WorldStepper::begin_episode`] (parameters asked for since the last one
//! take effect: a new world at the old one's place in its random stream) gives state 0;
//! then per step, [`WorldStepper::begin_step`], the choices offered through [`Lockstep`]
//! until [`WorldStepper::is_complete`] or the timeout, and [`WorldStepper::close_step`],
//! which steps the world with the absent agents not pushing and gives the rotation event,
//! the next state, who went missing or came back, and the diagnostics. A reset
//! ([`WorldStepper::reset`]) reseeds the world and abandons the episode.

use std::time::Duration;

use boxpush_msgs::{BoxState, LockstepStatus, PushChoice, RotationEvent};

use crate::lockstep::{Lockstep, Verdict};
use crate::{BoxWorld, Observation, StepError, StepOutcome, WorldError, WorldParams};

/// An agent that went missing or came back at the step just closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PresenceChange {
    /// The agent's id.
    pub agent: usize,
    /// True: it sent no choice in time (it does not push until it answers again); false:
    /// it is back.
    pub absent: bool,
}

/// What a closed step gives to publish and log.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedStep {
    /// The step's rotation event.
    pub event: RotationEvent,
    /// The state after it (step + 1).
    pub state: BoxState,
    /// The step that was pushed.
    pub pushed_step: u32,
    /// Agents without a choice this step.
    pub absent: Vec<u32>,
    /// Agents that went missing or came back, in id order.
    pub presence: Vec<PresenceChange>,
    /// The diagnostics to publish: when an agent was absent or the episode ended.
    pub diagnostics: Option<LockstepStatus>,
    /// The episode ended with this step.
    pub done: bool,
}

/// The world's side of a run; see the module documentation.
#[derive(Debug, Clone)]
pub struct WorldStepper {
    team_size: usize,
    planned_episodes: Option<u64>,
    world: BoxWorld,
    running_params: WorldParams,
    /// The seed the world was last made with, and its resets since.
    world_seed: u64,
    resets_in_world: u64,
    lockstep: Lockstep,
    absent: Vec<bool>,
    episode: u32,
    step: u32,
    observation: Observation,
    successes: u64,
    undecodable_choices: u64,
}

impl WorldStepper {
    /// A world for a team of `team_size`, seeded with `seed`, running `episodes` episodes
    /// (`None`: until stopped). Errors when the parameters are unusable.
    pub fn new(
        params: WorldParams,
        team_size: usize,
        seed: u64,
        episodes: Option<u64>,
    ) -> Result<Self, WorldError> {
        let world = BoxWorld::new(params.clone(), team_size, seed)?;
        let observation = world.observation();
        Ok(Self {
            team_size,
            planned_episodes: episodes,
            world,
            running_params: params,
            world_seed: seed,
            resets_in_world: 0,
            lockstep: Lockstep::new(team_size),
            absent: vec![false; team_size],
            episode: 0,
            step: 0,
            observation,
            successes: 0,
            undecodable_choices: 0,
        })
    }

    /// Starts the next episode and gives its first state; `None` once the planned episodes
    /// are done. `asked` is what `ros2 param set` holds now: if it differs from the running
    /// parameters, the world is rebuilt with it first (the second value says so: the
    /// scenery changed). Errors when the rebuilt world refuses the parameters.
    pub fn begin_episode(
        &mut self,
        asked: Option<WorldParams>,
    ) -> Result<Option<(BoxState, bool)>, WorldError> {
        if self
            .planned_episodes
            .is_some_and(|planned| u64::from(self.episode) >= planned)
        {
            return Ok(None);
        }
        let mut rebuilt = false;
        if let Some(asked) = asked.filter(|p| *p != self.running_params) {
            let mut world = BoxWorld::new(asked.clone(), self.team_size, self.world_seed)?;
            for _ in 0..self.resets_in_world {
                world.reset();
            }
            self.world = world;
            self.running_params = asked;
            rebuilt = true;
        }
        self.observation = self.world.reset();
        self.resets_in_world += 1;
        self.step = 0;
        Ok(Some((self.state(None), rebuilt)))
    }

    /// Starts collecting the choices for the current step.
    pub fn begin_step(&mut self) {
        self.lockstep.begin(self.episode, self.step);
    }

    /// Offers one received choice for the current step.
    pub fn offer(&mut self, choice: &PushChoice) -> Verdict {
        self.lockstep.offer(choice)
    }

    /// Counts a sample that did not decode as a choice; true for the first one.
    pub fn undecodable_choice(&mut self) -> bool {
        self.undecodable_choices += 1;
        self.undecodable_choices == 1
    }

    /// True once every agent has chosen for the current step.
    pub fn is_complete(&self) -> bool {
        self.lockstep.is_complete()
    }

    /// How long a step waits for the team's choices (the running parameters').
    pub fn choice_timeout(&self) -> Duration {
        Duration::from_millis(u64::from(self.running_params.lockstep.choice_timeout_ms))
    }

    /// A reset: a new world with `seed` and the running parameters, and a new episode id
    /// (the current episode is abandoned); [`WorldStepper::begin_episode`] starts it.
    /// Returns the new episode's id.
    pub fn reset(&mut self, seed: u64) -> Result<u32, WorldError> {
        self.world = BoxWorld::new(self.running_params.clone(), self.team_size, seed)?;
        self.world_seed = seed;
        self.resets_in_world = 0;
        self.episode = self.episode.saturating_add(1);
        Ok(self.episode)
    }

    /// Closes the current step: the world steps with the choices collected (absent agents
    /// do not push). After the episode's last step the next episode id is taken.
    pub fn close_step(&mut self) -> Result<ClosedStep, StepError> {
        let (regions, absent) = self.lockstep.close();
        let before = self.world.pose();
        let outcome = self.world.step_with_absent(regions)?;
        let event = RotationEvent {
            episode: self.episode,
            step: self.step,
            rotation_deg: f64::from(outcome.rotation_units)
                * self.running_params.unit_rotation_deg(),
            box_x_m: before.x_m,
            box_y_m: before.y_m,
            heading_deg: before.heading_deg,
            collided: outcome.collided,
            team_size: self.team_size as u32,
            pushing_agents: (self.team_size - absent.len()) as u32,
        };
        self.observation = outcome.observation;
        let pushed_step = self.step;
        self.step += 1;
        let state = self.state(Some(&outcome));
        let presence = self.presence_changes(&absent);
        let diagnostics =
            (!absent.is_empty() || outcome.done).then(|| self.lockstep.status(absent.clone()));
        if outcome.done {
            self.successes += u64::from(outcome.success);
            self.episode = self.episode.saturating_add(1);
        }
        Ok(ClosedStep {
            event,
            state,
            pushed_step,
            absent,
            presence,
            diagnostics,
            done: outcome.done,
        })
    }

    /// Who went missing and who came back, remembered for the next step.
    fn presence_changes(&mut self, absent: &[u32]) -> Vec<PresenceChange> {
        let mut changes = Vec::new();
        for (agent, was_absent) in self.absent.iter_mut().enumerate() {
            let now_absent = absent.contains(&(agent as u32));
            if now_absent != *was_absent {
                *was_absent = now_absent;
                changes.push(PresenceChange {
                    agent,
                    absent: now_absent,
                });
            }
        }
        changes
    }

    /// The state message at the current step.
    fn state(&self, outcome: Option<&StepOutcome>) -> BoxState {
        let pose = self.world.pose();
        BoxState {
            episode: self.episode,
            step: self.step,
            state: self.observation,
            x_m: pose.x_m,
            y_m: pose.y_m,
            heading_deg: pose.heading_deg,
            reward: outcome.map_or(0.0, |o| o.reward.total),
            done: outcome.is_some_and(|o| o.done),
            success: outcome.is_some_and(|o| o.success),
        }
    }

    /// The world, as it stands.
    pub fn world(&self) -> &BoxWorld {
        &self.world
    }

    /// The parameters the world runs on.
    pub fn running_params(&self) -> &WorldParams {
        &self.running_params
    }

    /// The current episode's id (after a run: the episodes completed or reset).
    pub fn episode(&self) -> u32 {
        self.episode
    }

    /// Episodes that ended at the goal.
    pub fn successes(&self) -> u64 {
        self.successes
    }

    /// Samples that did not decode as a choice.
    pub fn undecodable_choices(&self) -> u64 {
        self.undecodable_choices
    }

    /// The lockstep counters, with no one absent.
    pub fn status(&self) -> LockstepStatus {
        self.lockstep.status(Vec::new())
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::lockstep::Rejection;
    use crate::test_support::default_strong_params;

    fn params(max_steps: u32) -> WorldParams {
        let mut params = default_strong_params();
        params.episode.max_steps = max_steps;
        params
    }

    fn choice(agent_id: u32, episode: u32, step: u32) -> PushChoice {
        PushChoice {
            agent_id,
            episode,
            step,
            region: 3,
        }
    }

    /// Offers a choice for every agent in `present` at the current step and closes it.
    fn step(stepper: &mut WorldStepper, present: &[u32], episode: u32, step: u32) -> ClosedStep {
        stepper.begin_step();
        for &id in present {
            assert_eq!(stepper.offer(&choice(id, episode, step)), Verdict::Accepted);
        }
        assert_eq!(
            stepper.is_complete(),
            present.len() == stepper.team_size,
            "complete only with the whole team"
        );
        stepper.close_step().unwrap()
    }

    #[test]
    fn an_episode_runs_as_a_plain_world_runs_and_reports_at_its_end() {
        let mut stepper = WorldStepper::new(params(3), 2, 7, Some(1)).unwrap();
        let mut world = BoxWorld::new(params(3), 2, 7).unwrap();
        let (first, rebuilt) = stepper.begin_episode(None).unwrap().unwrap();
        assert!(!rebuilt);
        assert_eq!((first.episode, first.step, first.done), (0, 0, false));
        assert_eq!(first.state, world.reset());
        let regions = [Some(crate::Region::R3); 2];
        for k in 0..3 {
            let before = world.pose();
            let expected = world.step_with_absent(&regions).unwrap();
            let closed = step(&mut stepper, &[0, 1], 0, k);
            assert_eq!(closed.pushed_step, k);
            assert_eq!((closed.state.episode, closed.state.step), (0, k + 1));
            assert_eq!(closed.state.state, expected.observation);
            assert_eq!(closed.event.box_x_m, before.x_m);
            assert_eq!(
                closed.event.rotation_deg,
                f64::from(expected.rotation_units) * params(3).unit_rotation_deg()
            );
            assert_eq!(
                (closed.event.team_size, closed.event.pushing_agents),
                (2, 2)
            );
            assert!(closed.absent.is_empty() && closed.presence.is_empty());
            // Diagnostics only when someone is absent or the episode ends.
            assert_eq!(closed.diagnostics.is_some(), k == 2);
            assert_eq!(closed.done, k == 2);
        }
        assert_eq!(stepper.episode(), 1);
        assert_eq!(stepper.status().steps_total, 3);
        assert!(
            stepper.begin_episode(None).unwrap().is_none(),
            "one episode planned"
        );
    }

    #[test]
    fn an_absent_agent_does_not_push_and_is_reported_when_it_goes_and_comes_back() {
        let mut stepper = WorldStepper::new(params(10), 3, 1, None).unwrap();
        stepper.begin_episode(None).unwrap().unwrap();
        let gone = step(&mut stepper, &[0, 2], 0, 0);
        assert_eq!(gone.absent, vec![1]);
        assert_eq!(gone.event.pushing_agents, 2);
        assert_eq!(
            gone.presence,
            vec![PresenceChange {
                agent: 1,
                absent: true
            }]
        );
        assert_eq!(gone.diagnostics.unwrap().absent_agents, vec![1]);
        let still = step(&mut stepper, &[0, 2], 0, 1);
        assert!(still.presence.is_empty(), "said once");
        assert!(still.diagnostics.is_some());
        let back = step(&mut stepper, &[0, 1, 2], 0, 2);
        assert_eq!(
            back.presence,
            vec![PresenceChange {
                agent: 1,
                absent: false
            }]
        );
        assert!(back.diagnostics.is_none());
        assert_eq!(stepper.status().absent_total, 2);
    }

    #[test]
    fn choices_for_another_step_are_dropped_and_undecodable_ones_counted() {
        let mut stepper = WorldStepper::new(params(10), 1, 1, None).unwrap();
        stepper.begin_episode(None).unwrap().unwrap();
        step(&mut stepper, &[0], 0, 0);
        stepper.begin_step();
        assert!(matches!(
            stepper.offer(&choice(0, 0, 0)),
            Verdict::Rejected {
                why: Rejection::Late,
                first_of_kind: true
            }
        ));
        assert!(!stepper.is_complete());
        assert!(stepper.undecodable_choice());
        assert!(!stepper.undecodable_choice());
        assert_eq!(stepper.undecodable_choices(), 2);
        let closed = stepper.close_step().unwrap();
        assert_eq!(closed.absent, vec![0]);
        assert_eq!(stepper.status().late_choices, 1);
    }

    #[test]
    fn new_parameters_take_effect_at_the_next_episode_at_the_same_place_in_the_stream() {
        let mut stepper = WorldStepper::new(params(2), 2, 9, None).unwrap();
        for episode in 0..2 {
            stepper.begin_episode(Some(params(2))).unwrap().unwrap();
            step(&mut stepper, &[0, 1], episode, 0);
            step(&mut stepper, &[0, 1], episode, 1);
        }
        let mut changed = params(2);
        changed.lockstep.choice_timeout_ms = 250;
        let (state, rebuilt) = stepper
            .begin_episode(Some(changed.clone()))
            .unwrap()
            .unwrap();
        assert!(rebuilt);
        assert_eq!(stepper.choice_timeout(), Duration::from_millis(250));
        assert_eq!(state.episode, 2);
        // The third reset of a world with this seed, as if it had run on the new values.
        let mut world = BoxWorld::new(changed.clone(), 2, 9).unwrap();
        world.reset();
        world.reset();
        assert_eq!(state.state, world.reset());
        assert_eq!(stepper.world().regions(), world.regions());
        let (_, again) = stepper.begin_episode(Some(changed)).unwrap().unwrap();
        assert!(!again, "unchanged parameters rebuild nothing");
    }

    #[test]
    fn a_reset_reseeds_the_world_and_abandons_the_episode() {
        let mut stepper = WorldStepper::new(params(10), 2, 1, Some(3)).unwrap();
        stepper.begin_episode(None).unwrap().unwrap();
        step(&mut stepper, &[0, 1], 0, 0);
        assert_eq!(stepper.reset(42).unwrap(), 1);
        let (state, _) = stepper.begin_episode(None).unwrap().unwrap();
        assert_eq!((state.episode, state.step), (1, 0));
        let mut world = BoxWorld::new(params(10), 2, 42).unwrap();
        assert_eq!(state.state, world.reset());
        assert_eq!(stepper.world().regions(), world.regions());
        assert_eq!(stepper.successes(), 0);
    }

    #[test]
    fn unusable_parameters_are_refused() {
        let mut bad = params(10);
        bad.episode.max_steps = 0;
        assert!(WorldStepper::new(bad.clone(), 2, 1, None).is_err());
        let mut stepper = WorldStepper::new(params(10), 2, 1, None).unwrap();
        assert!(stepper.begin_episode(Some(bad)).is_err());
    }
}
