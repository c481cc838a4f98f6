//! The team reward R = w1 R_dis + w2 R_rot + w3 R_col + w4 R_goal (paper,
//! Table 1). The paper names the four terms but not their forms; these are
//! reconstructions:
//!
//! - R_dis: metres of progress towards the goal point in this step,
//!   `distance before - distance after` (negative when moving away).
//! - R_rot: progress of the box's long side towards the corridor axis,
//!   `|sin(heading after)| - |sin(heading before)|`. The long side lies along
//!   box y, so it is parallel to the corridor (world x) at headings of +/-90
//!   deg, where |sin| = 1.
//! - R_col: -1 when the move was rejected for a collision, else 0.
//! - R_goal: +1 on the step the box centre reaches the finish line, else 0.
//!
//! A rejected move leaves the box where it was, so its R_dis and R_rot are 0.

use crate::params::RewardParams;

/// One step's reward: the weighted total and the four raw (unweighted) terms.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reward {
    /// `w_distance * distance + w_rotation * rotation + w_collision * collision + w_goal * goal`.
    pub total: f64,
    /// R_dis: distance to the goal point before the step minus after, metres.
    pub distance: f64,
    /// R_rot: `|sin(heading after)| - |sin(heading before)|`.
    pub rotation: f64,
    /// R_col: -1 when the move was rejected for a collision, else 0.
    pub collision: f64,
    /// R_goal: +1 when the box centre reached the finish line this step, else 0.
    pub goal: f64,
}

impl Reward {
    /// Weigh the four raw terms.
    pub fn weighted(
        weights: &RewardParams,
        distance: f64,
        rotation: f64,
        collision: f64,
        goal: f64,
    ) -> Reward {
        Reward {
            total: weights.w_distance * distance
                + weights.w_rotation * rotation
                + weights.w_collision * collision
                + weights.w_goal * goal,
            distance,
            rotation,
            collision,
            goal,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_apply_to_each_term() {
        let w = RewardParams {
            w_distance: 1.0,
            w_rotation: 2.0,
            w_collision: 3.0,
            w_goal: 10.0,
        };
        let r = Reward::weighted(&w, 0.5, 0.25, -1.0, 1.0);
        assert_eq!(r.total, 0.5 + 0.5 - 3.0 + 10.0);
        assert_eq!(
            (r.distance, r.rotation, r.collision, r.goal),
            (0.5, 0.25, -1.0, 1.0)
        );
    }
}
