//! Helpers shared by the unit tests.

use crate::params::*;

/// The strong-agent task. These numbers mirror `config/strong.yaml`
/// (`box_world: ros__parameters:`); the real defaults live there, and this
/// copy only exists so the crate's tests need no config loader.
pub(crate) fn default_strong_params() -> WorldParams {
    WorldParams {
        field: FieldParams {
            width_m: 24.0,
            height_m: 10.0,
        },
        obstacle: ObstacleParams {
            centre_x_m: 12.0,
            centre_y_m: 5.0,
            radius_m: 2.0,
        },
        box_: BoxParams {
            width_m: 1.0,
            length_m: 4.0,
            start_x_m: 4.0,
            start_y_m: 5.0,
            start_heading_deg: 0.0,
        },
        goal: GoalParams {
            x_m: 21.0,
            y_m: 5.0,
            finish_x_m: 21.0,
        },
        push: PushParams {
            unit_rotation_deg: 5.0,
            translation_m: 0.25,
            ring_moves_per_step: 3,
        },
        sensing: SensingParams { range_m: 1.0 },
        episode: EpisodeParams { max_steps: 150 },
        lockstep: LockstepParams {
            choice_timeout_ms: 1000,
            startup_timeout_s: 30.0,
        },
        reward: RewardParams {
            w_distance: 1.0,
            w_rotation: 1.0,
            w_collision: 1.0,
            w_goal: 10.0,
        },
    }
}
