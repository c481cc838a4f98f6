//! The one way the world's messages go into [`ActionMaps`]: the live analyst node feeds
//! each message it hears through [`feed`], and offline bag analysis ([`crate::offline`])
//! each message it decodes, so the two judge every message alike.
//!
//! What happens to a message:
//!
//! - Its episode id moves up by the source's offset ([`ActionMaps::begin_source`]: 0 for the
//!   first source, which is all the live node ever has; each further bag's episodes after
//!   the previous bags').
//! - A state is always taken.
//! - A rotation event repeating an (episode, step) already taken is dropped and counted by
//!   the maps ([`crate::RejectedEvents::duplicate`]), and is not refused: the same message
//!   delivered or recorded twice is not damage.
//! - A damaged rotation event (non-finite, off the unit grid, too large) is refused: an
//!   `Err` names it, and the maps count it too ([`crate::RejectedEvents::damaged`]). The
//!   caller decides what a refusal costs (the live node counts it, `boxpush analyze` stops
//!   naming the message unless `--partial`).
//! - Order does not matter: the maps give the same counts for any interleaving.

use boxpush_msgs::{BoxState, RotationEvent};

use crate::action_map::{ActionMaps, EventError};

/// One of the world's messages the maps take.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldMessage {
    /// From `/box_world/rotation`.
    Rotation(RotationEvent),
    /// From `/box_world/state`.
    State(BoxState),
}

/// Feeds one message to `maps`, its episode moved up by `episode_offset`; see the module
/// documentation. `Err` only for a damaged rotation event.
pub fn feed(
    maps: &mut ActionMaps,
    message: WorldMessage,
    episode_offset: u32,
) -> Result<(), EventError> {
    match message {
        WorldMessage::Rotation(mut event) => {
            event.episode = event.episode.saturating_add(episode_offset);
            match maps.add_rotation(&event) {
                Ok(()) | Err(EventError::Duplicate { .. }) => Ok(()),
                Err(damaged) => Err(damaged),
            }
        }
        WorldMessage::State(mut state) => {
            state.episode = state.episode.saturating_add(episode_offset);
            maps.add_state(&state);
            Ok(())
        }
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use crate::params::{ActionMapParams, RegionShape};

    fn maps() -> ActionMaps {
        let params = ActionMapParams {
            learning_region: BTreeMap::from([(
                "all".to_owned(),
                RegionShape {
                    rectangle_m: Some(vec![0.0, 10.0, 0.0, 10.0]),
                    polygon_m: None,
                },
            )]),
            min_count_per_run: 1.0,
            successful_episodes_only: true,
            distinct_runs_only: false,
        };
        ActionMaps::new(5.0, &params, 10.0, 10.0).unwrap()
    }

    fn rotation(episode: u32, step: u32, rotation_deg: f64) -> WorldMessage {
        WorldMessage::Rotation(RotationEvent {
            episode,
            step,
            rotation_deg,
            box_x_m: 5.0,
            box_y_m: 5.0,
            ..RotationEvent::default()
        })
    }

    fn done(episode: u32) -> WorldMessage {
        WorldMessage::State(BoxState {
            episode,
            done: true,
            success: true,
            ..BoxState::default()
        })
    }

    #[test]
    fn a_repeat_is_dropped_and_counted_but_not_refused() {
        let mut maps = maps();
        feed(&mut maps, rotation(0, 0, 5.0), 0).unwrap();
        feed(&mut maps, rotation(0, 0, 10.0), 0).unwrap();
        assert_eq!(maps.events().len(), 1);
        assert_eq!(maps.events()[0].magnitude_units, 1, "the first one stays");
        assert_eq!(maps.rejected().duplicate, 1);
        assert_eq!(maps.rejected().damaged(), 0);
    }

    #[test]
    fn damaged_events_are_refused_and_counted() {
        let mut maps = maps();
        let damaged = [
            rotation(0, 0, f64::NAN),
            rotation(0, 1, 7.0),
            rotation(0, 2, 5.0 * 20_000.0),
        ];
        for message in damaged {
            assert!(feed(&mut maps, message, 0).is_err());
        }
        assert!(maps.events().is_empty());
        let rejected = maps.rejected();
        assert_eq!(
            (
                rejected.non_finite,
                rejected.off_grid,
                rejected.too_large,
                rejected.duplicate
            ),
            (1, 1, 1, 0)
        );
        // A refused event leaves its (episode, step) free.
        feed(&mut maps, rotation(0, 0, 5.0), 0).unwrap();
        assert_eq!(maps.events().len(), 1);
    }

    #[test]
    fn the_offset_moves_rotations_and_states_alike_and_order_does_not_matter() {
        let messages = [rotation(0, 0, 5.0), rotation(0, 1, -10.0), done(0)];
        let mut in_order = maps();
        for message in messages.clone() {
            feed(&mut in_order, message, 7).unwrap();
        }
        let mut reversed = maps();
        for message in messages.into_iter().rev() {
            feed(&mut reversed, message, 7).unwrap();
        }
        assert_eq!(in_order.counts(), reversed.counts());
        assert_eq!(in_order.counts().episodes_counted, 1);
        assert!(in_order.events().iter().all(|e| e.episode == 7));
        assert_eq!(in_order.next_free_episode(), 8);
    }

    #[test]
    fn an_offset_saturates_instead_of_wrapping() {
        let mut maps = maps();
        feed(&mut maps, rotation(5, 0, 5.0), u32::MAX - 1).unwrap();
        assert_eq!(maps.events()[0].episode, u32::MAX);
    }
}
