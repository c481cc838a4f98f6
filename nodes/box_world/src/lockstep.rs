//! The world's side of the lockstep protocol (docs/lockstep.md), without DDS: which choices
//! count for the step being collected, which are dropped and why, and who was absent.
//!
//! For step `k` of episode `e` the world holds at most one choice per agent id
//! `0..team_size`. A choice is dropped, counted by kind and never applied when its agent id
//! is not in the team, when its region is not 1..6, when it answers an earlier
//! `(episode, step)` (late) or a later one (future: no state for it has been published), or
//! when the agent already chose for this step (duplicate); the first that applies names it. When the step closes, by all choices
//! arriving or by the timeout, an agent without a choice is absent: it does not push.

use boxpush_msgs::{LockstepStatus, PushChoice};

use crate::Region;

/// Why a choice was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// For an earlier episode or step than the one being collected.
    Late,
    /// For a later episode or step than the one being collected.
    Future,
    /// A second choice of the same agent for the same step.
    Duplicate,
    /// A region outside 1..6.
    InvalidRegion,
    /// An agent id outside `0..team_size`.
    UnknownAgent,
}

impl Rejection {
    /// Every kind, in the order of [`LockstepStatus`]'s counters.
    pub const ALL: [Rejection; 5] = [
        Rejection::Late,
        Rejection::Future,
        Rejection::Duplicate,
        Rejection::InvalidRegion,
        Rejection::UnknownAgent,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// What the log says about this kind.
    pub fn describe(self) -> &'static str {
        match self {
            Rejection::Late => "answers an earlier step or episode (late)",
            Rejection::Future => "answers a step or episode not yet published (future)",
            Rejection::Duplicate => "repeats an agent's choice for the same step (duplicate)",
            Rejection::InvalidRegion => "has a region outside 1..6",
            Rejection::UnknownAgent => "has an agent id outside the team",
        }
    }
}

/// What became of an offered choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Taken for the current step.
    Accepted,
    /// Dropped; `first_of_kind` is true the first time this kind is seen, so the caller
    /// logs each kind once.
    Rejected {
        /// Why.
        why: Rejection,
        /// The first rejection of this kind since the world started.
        first_of_kind: bool,
    },
}

/// The choices of the step being collected, and the counters since the world started.
#[derive(Debug, Clone)]
pub struct Lockstep {
    team_size: usize,
    episode: u32,
    step: u32,
    choices: Vec<Option<Region>>,
    received: usize,
    rejected: [u64; 5],
    steps_total: u64,
    absent_total: u64,
}

impl Lockstep {
    /// A lockstep for a team of `team_size`, collecting nothing yet.
    pub fn new(team_size: usize) -> Self {
        Self {
            team_size,
            episode: 0,
            step: 0,
            choices: vec![None; team_size],
            received: 0,
            rejected: [0; 5],
            steps_total: 0,
            absent_total: 0,
        }
    }

    /// Starts collecting the choices for `step` of `episode` (the state just published).
    pub fn begin(&mut self, episode: u32, step: u32) {
        self.episode = episode;
        self.step = step;
        self.choices.iter_mut().for_each(|c| *c = None);
        self.received = 0;
    }

    /// Offers one received choice for the current step.
    pub fn offer(&mut self, choice: &PushChoice) -> Verdict {
        // Malformed before untimely: a bad id or region is reported as such whenever it
        // arrives.
        let why = if choice.agent_id as usize >= self.team_size {
            Some(Rejection::UnknownAgent)
        } else if Region::from_index(choice.region).is_none() {
            Some(Rejection::InvalidRegion)
        } else {
            match (choice.episode, choice.step).cmp(&(self.episode, self.step)) {
                std::cmp::Ordering::Less => Some(Rejection::Late),
                std::cmp::Ordering::Greater => Some(Rejection::Future),
                std::cmp::Ordering::Equal => None,
            }
        };
        let why = why.or_else(|| {
            let slot = &mut self.choices[choice.agent_id as usize];
            if slot.is_some() {
                Some(Rejection::Duplicate)
            } else {
                *slot = Region::from_index(choice.region);
                self.received += 1;
                None
            }
        });
        match why {
            None => Verdict::Accepted,
            Some(why) => {
                let count = &mut self.rejected[why.index()];
                *count += 1;
                Verdict::Rejected {
                    why,
                    first_of_kind: *count == 1,
                }
            }
        }
    }

    /// True once every agent has chosen for the current step.
    pub fn is_complete(&self) -> bool {
        self.received == self.team_size
    }

    /// Closes the current step: the regions to apply (`None` = absent, not pushing) and
    /// the absent agents' ids.
    pub fn close(&mut self) -> (&[Option<Region>], Vec<u32>) {
        let absent: Vec<u32> = (0..self.team_size as u32)
            .filter(|&id| self.choices[id as usize].is_none())
            .collect();
        self.steps_total += 1;
        self.absent_total += absent.len() as u64;
        (&self.choices, absent)
    }

    /// Dropped choices of one kind since the world started.
    pub fn rejected(&self, why: Rejection) -> u64 {
        self.rejected[why.index()]
    }

    /// Dropped choices of every kind since the world started.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// The diagnostics message for the step just closed.
    pub fn status(&self, absent_agents: Vec<u32>) -> LockstepStatus {
        LockstepStatus {
            episode: self.episode,
            step: self.step,
            team_size: self.team_size as u32,
            absent_agents,
            steps_total: self.steps_total,
            absent_total: self.absent_total,
            late_choices: self.rejected(Rejection::Late),
            future_choices: self.rejected(Rejection::Future),
            duplicate_choices: self.rejected(Rejection::Duplicate),
            invalid_region_choices: self.rejected(Rejection::InvalidRegion),
            unknown_agent_choices: self.rejected(Rejection::UnknownAgent),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn choice(agent_id: u32, episode: u32, step: u32, region: u8) -> PushChoice {
        PushChoice {
            agent_id,
            episode,
            step,
            region,
        }
    }

    #[test]
    fn a_full_step_is_complete_and_nobody_is_absent() {
        let mut lockstep = Lockstep::new(3);
        lockstep.begin(2, 5);
        for id in 0..3 {
            assert!(!lockstep.is_complete());
            assert_eq!(
                lockstep.offer(&choice(id, 2, 5, 1 + id as u8)),
                Verdict::Accepted
            );
        }
        assert!(lockstep.is_complete());
        let (regions, absent) = lockstep.close();
        assert_eq!(
            regions,
            &[Some(Region::R1), Some(Region::R2), Some(Region::R3)]
        );
        assert!(absent.is_empty());
    }

    #[test]
    fn bad_choices_are_counted_by_kind_and_never_applied() {
        let mut lockstep = Lockstep::new(3);
        lockstep.begin(2, 5);
        let cases = [
            (choice(3, 2, 5, 1), Rejection::UnknownAgent),
            (choice(u32::MAX, 2, 5, 1), Rejection::UnknownAgent),
            (choice(0, 2, 4, 1), Rejection::Late),
            (choice(0, 1, 99, 1), Rejection::Late),
            (choice(0, 2, 6, 1), Rejection::Future),
            (choice(0, 3, 0, 1), Rejection::Future),
            (choice(0, 2, 5, 0), Rejection::InvalidRegion),
            (choice(0, 2, 5, 7), Rejection::InvalidRegion),
            (choice(0, 2, 5, 255), Rejection::InvalidRegion),
            (choice(0, 9, 9, 0), Rejection::InvalidRegion),
        ];
        for (i, (bad, why)) in cases.iter().enumerate() {
            let verdict = lockstep.offer(bad);
            let Verdict::Rejected {
                why: got,
                first_of_kind,
            } = verdict
            else {
                panic!("case {i} accepted");
            };
            assert_eq!(got, *why, "case {i}");
            assert_eq!(first_of_kind, i == 0 || cases[i - 1].1 != *why, "case {i}");
        }
        assert_eq!(lockstep.offer(&choice(1, 2, 5, 6)), Verdict::Accepted);
        assert!(matches!(
            lockstep.offer(&choice(1, 2, 5, 2)),
            Verdict::Rejected {
                why: Rejection::Duplicate,
                first_of_kind: true
            }
        ));
        let (regions, absent) = lockstep.close();
        assert_eq!(
            regions,
            &[None, Some(Region::R6), None],
            "only the good choice counts"
        );
        assert_eq!(absent, vec![0, 2]);
        let status = lockstep.status(absent);
        assert_eq!(
            (
                status.unknown_agent_choices,
                status.late_choices,
                status.future_choices,
                status.invalid_region_choices,
                status.duplicate_choices
            ),
            (2, 2, 2, 4, 1)
        );
        assert_eq!((status.steps_total, status.absent_total), (1, 2));
        assert_eq!(lockstep.rejected_total(), 11);
    }

    #[test]
    fn a_new_step_forgets_the_old_choices_but_not_the_counts() {
        let mut lockstep = Lockstep::new(2);
        lockstep.begin(0, 0);
        lockstep.offer(&choice(0, 0, 0, 3));
        let _ = lockstep.close();
        lockstep.begin(0, 1);
        assert!(matches!(
            lockstep.offer(&choice(1, 0, 0, 3)),
            Verdict::Rejected {
                why: Rejection::Late,
                ..
            }
        ));
        assert_eq!(lockstep.offer(&choice(0, 0, 1, 4)), Verdict::Accepted);
        let (regions, absent) = lockstep.close();
        assert_eq!(regions, &[Some(Region::R4), None]);
        assert_eq!(absent, vec![1]);
        assert_eq!(lockstep.status(vec![]).absent_total, 2);
    }
}
