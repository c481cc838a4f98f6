//! [`BoxWorld`]: the world a task config names, behind one interface.
//!
//! The trainer, the evaluator, the box_world node and the benchmarks drive a
//! `BoxWorld` and never ask which world it is. `box_world.model` in the task
//! config picks it: the reconstruction ([`ReconstructionWorld`]) or the
//! authors' environment ([`AuthorsWorld`]). What the interface promises of
//! both:
//!
//! - actions are [`Region`]s, in the order of [`Region::ALL`]: region index
//!   `i` is the authors' action `i` (0 right-top .. 5 bottom);
//! - poses are metres (the authors' pixels times `authors.metres_per_px`,
//!   y still pointing down) and headings whole units of the unit rotation;
//! - [`StepOutcome::terminal`] marks the transitions a learner must not
//!   bootstrap past: the goal in both, a collision in the authors' world;
//!   the step limit never.
//!
//! The authors' world has no initial regions (an agent stands where it
//! pushes) and no randomness, so `reset` and `reset_with_regions` both start
//! from the fixed start and draw nothing.

use crate::authors::{AuthorsParams, AuthorsWorld, NO_PUSH};
use crate::error::{StepError, WorldError};
use crate::params::{WorldModel, WorldParams};
use crate::region::Region;
use crate::reward::Reward;
use crate::sensing::Observation;
use crate::world::{BoxPose, ReconstructionWorld, StepOutcome};

/// A box-pushing world for one team, of the model its parameters name.
#[derive(Debug, Clone)]
pub struct BoxWorld {
    params: WorldParams,
    seed: u64,
    inner: Inner,
}

#[derive(Debug, Clone)]
enum Inner {
    Reconstruction(Box<ReconstructionWorld>),
    Authors(Box<AuthorsRun>),
}

/// The authors' world and what the interface reports beyond it.
#[derive(Debug, Clone)]
struct AuthorsRun {
    world: AuthorsWorld,
    /// The regions of the last step (or of `reset_with_regions`).
    regions: Vec<Region>,
    actions: Vec<u8>,
    episode_index: Option<u64>,
    observation: Observation,
}

impl BoxWorld {
    /// A world for a team of `team_size` agents; `seed` seeds the
    /// reconstruction's initial regions (the authors' world draws nothing).
    /// Errors when the parameters of the chosen model are unusable.
    pub fn new(params: WorldParams, team_size: usize, seed: u64) -> Result<BoxWorld, WorldError> {
        let inner = match params.model {
            WorldModel::Reconstruction => Inner::Reconstruction(Box::new(
                ReconstructionWorld::new(params.clone(), team_size, seed)?,
            )),
            WorldModel::Authors => {
                let world = AuthorsWorld::new(params.authors.clone(), team_size)?;
                let observation = world.state();
                Inner::Authors(Box::new(AuthorsRun {
                    world,
                    regions: vec![Region::ALL[0]; team_size],
                    actions: vec![NO_PUSH; team_size],
                    episode_index: None,
                    observation,
                }))
            }
        };
        Ok(BoxWorld {
            params,
            seed,
            inner,
        })
    }

    /// Starts the next episode and returns its first observation: in the
    /// reconstruction from initial regions drawn from the world's stream, in
    /// the authors' world from the fixed start.
    pub fn reset(&mut self) -> Observation {
        match &mut self.inner {
            Inner::Reconstruction(w) => w.reset(),
            Inner::Authors(run) => run.reset(),
        }
    }

    /// Starts the next episode with the given initial regions (one per
    /// agent). The authors' world has no initial regions: it checks the
    /// count and starts from the fixed start.
    pub fn reset_with_regions(&mut self, regions: &[Region]) -> Result<Observation, StepError> {
        match &mut self.inner {
            Inner::Reconstruction(w) => w.reset_with_regions(regions),
            Inner::Authors(run) => {
                run.check_team(regions.len())?;
                run.regions.copy_from_slice(regions);
                Ok(run.reset())
            }
        }
    }

    /// One step with every agent's chosen region (`chosen[i]` for agent `i`).
    #[inline]
    pub fn step(&mut self, chosen: &[Region]) -> Result<StepOutcome, StepError> {
        match &mut self.inner {
            Inner::Reconstruction(w) => w.step(chosen),
            Inner::Authors(run) => {
                run.check_team(chosen.len())?;
                for (a, r) in run.actions.iter_mut().zip(chosen) {
                    *a = authors_action(*r);
                }
                run.regions.copy_from_slice(chosen);
                run.step(self.params.authors.metres_per_px)
            }
        }
    }

    /// One step in which some agents may be absent (`None`): an absent agent
    /// does not push (the authors' action 6).
    pub fn step_with_absent(
        &mut self,
        chosen: &[Option<Region>],
    ) -> Result<StepOutcome, StepError> {
        match &mut self.inner {
            Inner::Reconstruction(w) => w.step_with_absent(chosen),
            Inner::Authors(run) => {
                run.check_team(chosen.len())?;
                for ((a, r), want) in run.actions.iter_mut().zip(&mut run.regions).zip(chosen) {
                    *a = want.map_or(NO_PUSH, authors_action);
                    if let Some(want) = want {
                        *r = *want;
                    }
                }
                run.step(self.params.authors.metres_per_px)
            }
        }
    }

    /// The box's pose now, metres.
    pub fn pose(&self) -> BoxPose {
        match &self.inner {
            Inner::Reconstruction(w) => w.pose(),
            Inner::Authors(run) => authors_pose(&run.world, self.params.authors.metres_per_px),
        }
    }

    /// The current observation (the last one `reset` or `step` returned).
    pub fn observation(&self) -> Observation {
        match &self.inner {
            Inner::Reconstruction(w) => w.observation(),
            Inner::Authors(run) => run.observation,
        }
    }

    /// Each agent's current region.
    pub fn regions(&self) -> &[Region] {
        match &self.inner {
            Inner::Reconstruction(w) => w.regions(),
            Inner::Authors(run) => &run.regions,
        }
    }

    /// Steps taken in the current episode.
    pub fn step_index(&self) -> u32 {
        match &self.inner {
            Inner::Reconstruction(w) => w.step_index(),
            Inner::Authors(run) => run.world.step_index(),
        }
    }

    /// 0-based index of the current episode; `None` before the first.
    pub fn episode_index(&self) -> Option<u64> {
        match &self.inner {
            Inner::Reconstruction(w) => w.episode_index(),
            Inner::Authors(run) => run.episode_index,
        }
    }

    /// Whether no episode is running: `step` would refuse.
    pub fn is_done(&self) -> bool {
        match &self.inner {
            Inner::Reconstruction(w) => w.is_done(),
            Inner::Authors(run) => !run.world.is_running(),
        }
    }

    /// Number of agents.
    pub fn team_size(&self) -> usize {
        match &self.inner {
            Inner::Reconstruction(w) => w.team_size(),
            Inner::Authors(run) => run.world.team_size(),
        }
    }

    /// The seed the world was built with.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The parameters the world was built with.
    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    /// Unit rotations in a full turn.
    pub fn units_per_turn(&self) -> u32 {
        match &self.inner {
            Inner::Reconstruction(w) => w.units_per_turn(),
            Inner::Authors(run) => run.world.units_per_turn(),
        }
    }

    /// The reconstruction world, when that is the model in use.
    pub fn as_reconstruction(&self) -> Option<&ReconstructionWorld> {
        match &self.inner {
            Inner::Reconstruction(w) => Some(w),
            Inner::Authors(_) => None,
        }
    }

    /// The authors' world, when that is the model in use.
    pub fn as_authors(&self) -> Option<&AuthorsWorld> {
        match &self.inner {
            Inner::Reconstruction(_) => None,
            Inner::Authors(run) => Some(&run.world),
        }
    }
}

/// The authors' action for a region: `Region::ALL` order, from 0.
fn authors_action(region: Region) -> u8 {
    region.index() - 1
}

fn authors_pose(world: &AuthorsWorld, metres_per_px: f64) -> BoxPose {
    let p = world.pose();
    BoxPose {
        x_m: p.x_px * metres_per_px,
        y_m: p.y_px * metres_per_px,
        heading_units: p.heading_units,
        heading_deg: world.heading_deg(),
    }
}

impl AuthorsRun {
    fn check_team(&self, got: usize) -> Result<(), StepError> {
        let expected = self.world.team_size();
        if got == expected {
            Ok(())
        } else {
            Err(StepError::WrongTeamSize { expected, got })
        }
    }

    fn reset(&mut self) -> Observation {
        self.observation = self.world.reset();
        self.episode_index = Some(self.episode_index.map_or(0, |e| e + 1));
        self.observation
    }

    fn step(&mut self, metres_per_px: f64) -> Result<StepOutcome, StepError> {
        let s = self.world.step(&self.actions)?;
        self.observation = s.state;
        Ok(StepOutcome {
            observation: s.state,
            reward: Reward {
                total: s.reward.total,
                distance: s.reward.distance,
                rotation: s.reward.rotation,
                collision: s.reward.collision,
                goal: s.reward.goal,
            },
            done: s.done,
            terminal: s.terminal,
            success: s.success,
            collided: s.collided,
            rotation_units: s.rotation_units,
            // The authors' world never undoes a move: a collision ends the
            // episode after it.
            rotation_applied: true,
            translation_units: s.translation_units,
            pose: authors_pose(&self.world, metres_per_px),
            step_index: s.step_index,
        })
    }
}

/// The authors' parameters of a world, for code that needs the pixels.
pub fn authors_params(params: &WorldParams) -> Option<&AuthorsParams> {
    (params.model == WorldModel::Authors).then_some(&params.authors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn authors(team: usize) -> BoxWorld {
        let params = WorldParams {
            model: WorldModel::Authors,
            ..WorldParams::default()
        };
        BoxWorld::new(params, team, 0).expect("the authors' defaults are valid")
    }

    #[test]
    fn the_authors_world_reports_metres_and_the_fixed_start() {
        let mut w = authors(2);
        assert!(w.is_done());
        w.reset();
        let p = w.pose();
        assert_eq!((p.x_m, p.y_m, p.heading_units), (1.2, 2.4, 0));
        // Regions 2 and 3 (left-bottom, left-top) push along the heading and
        // their turns cancel: 10 px forward.
        let out = w.step(&[Region::ALL[2], Region::ALL[3]]).expect("step");
        assert_eq!(out.translation_units, [2, 0]);
        assert_eq!(out.rotation_units, 0);
        assert!((out.pose.x_m - 1.3).abs() < 1e-12, "{}", out.pose.x_m);
        assert!(!out.terminal && !out.done && out.rotation_applied);
        assert_eq!(w.regions(), &[Region::ALL[2], Region::ALL[3]]);
    }

    #[test]
    fn an_absent_agent_does_not_push() {
        let mut w = authors(2);
        w.reset();
        let out = w
            .step_with_absent(&[Some(Region::ALL[2]), None])
            .expect("step");
        // One push from region 2: 5 px forward, +1 unit.
        assert_eq!((out.translation_units, out.rotation_units), ([1, 0], 1));
    }

    #[test]
    fn a_collision_is_terminal_and_the_step_limit_is_not() {
        let mut w = authors(1);
        w.reset();
        // Region 4 pushes sideways into a room wall until it collides.
        let mut last = None;
        for _ in 0..100 {
            let out = w.step(&[Region::ALL[4]]).expect("step");
            last = Some(out);
            if out.done {
                break;
            }
        }
        let out = last.expect("a step");
        assert!(out.done && out.collided && out.terminal && !out.success);
        assert!(w.is_done());
        assert!(
            w.step(&[Region::ALL[4]]).is_err(),
            "a finished episode refuses steps"
        );

        let mut params = WorldParams {
            model: WorldModel::Authors,
            ..WorldParams::default()
        };
        params.authors.max_steps = 3;
        let mut w = BoxWorld::new(params, 2, 0).expect("world");
        w.reset();
        let mut out = None;
        for _ in 0..3 {
            // Alternate left turns and right turns in place: no progress, no hit.
            out = Some(w.step(&[Region::ALL[2], Region::ALL[1]]).expect("step"));
        }
        let out = out.expect("a step");
        assert!(out.done && !out.terminal && !out.collided);
    }

    #[test]
    fn the_wrong_team_size_is_refused() {
        let mut w = authors(3);
        assert!(matches!(
            w.reset_with_regions(&[Region::ALL[0]]),
            Err(StepError::WrongTeamSize {
                expected: 3,
                got: 1
            })
        ));
        w.reset();
        assert!(w.step(&[Region::ALL[0]; 2]).is_err());
    }

    #[test]
    fn the_reconstruction_runs_behind_the_same_interface() {
        let mut w = BoxWorld::new(WorldParams::default(), 2, 5).expect("world");
        assert!(w.as_reconstruction().is_some() && w.as_authors().is_none());
        w.reset();
        let out = w.step(&[Region::R1, Region::R2]).expect("step");
        assert_eq!(out.terminal, out.success);
    }
}
