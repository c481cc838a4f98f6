//! Recorded episodes for [`crate::render`]: a bag's rotation events and push choices, or a
//! step log's rows, as the steps of each episode in step order.
//!
//! A bag's `/box_world/rotation` events give the steps and its `/team/push_choice`
//! messages the regions, each with the number of agents that chose it (an agent's first
//! choice for a step is the one the world takes; later ones it drops). A step log has no
//! choices; its rows come in as [`RenderStep`]s through [`Collect`].

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use boxpush_msgs::{from_cdr, PushChoice, RotationEvent, PUSH_CHOICE_TOPIC, ROTATION_TOPIC};
use boxpush_recorder::{ProjectType, ReadOptions};

use crate::offline::{locate, open_bag, OfflineError};
use crate::render::RenderStep;

/// One episode of the recording, its steps in step order.
#[derive(Debug)]
pub struct Episode {
    /// The episode's number as recorded.
    pub number: u32,
    /// Its steps, in step order.
    pub steps: Vec<RenderStep>,
}

/// What a recording held.
#[derive(Debug)]
pub struct Recording {
    /// In the order the recording first mentions them.
    pub episodes: Vec<Episode>,
    /// Whether the steps carry the agents' regions.
    pub has_regions: bool,
    /// Things worth saying that did not stop the render.
    pub notes: Vec<String>,
}

/// Steps keyed by (episode, step), kept in the order episodes first appear.
#[derive(Debug, Default)]
pub struct Collect {
    order: Vec<u32>,
    by_episode: HashMap<u32, BTreeMap<u32, RenderStep>>,
}

impl Collect {
    /// Adds a step; false if the episode already has one with its number.
    pub fn add(&mut self, step: RenderStep) -> bool {
        let steps = self.by_episode.entry(step.episode).or_insert_with(|| {
            self.order.push(step.episode);
            BTreeMap::new()
        });
        if steps.contains_key(&step.step) {
            return false;
        }
        steps.insert(step.step, step);
        true
    }

    /// The episodes, in the order they first appeared, each in step order.
    pub fn into_episodes(mut self) -> Vec<Episode> {
        self.order
            .iter()
            .map(|&number| Episode {
                number,
                steps: self
                    .by_episode
                    .remove(&number)
                    .unwrap_or_default()
                    .into_values()
                    .collect(),
            })
            .collect()
    }
}

/// The episodes of the bag at `path` (opened as `boxpush analyze` opens one, without
/// `--partial`). A bag without the rotation topic, or with a message that does not decode,
/// is refused naming the file and the message.
pub fn read_bag(path: &Path) -> Result<Recording, OfflineError> {
    let (reader, _recovered, _note) = open_bag(path, ReadOptions::default(), false)?;
    let info = reader.info();
    let has = |topic: &str, kind: ProjectType| {
        info.topics
            .iter()
            .any(|t| t.name == topic && t.project_type == Some(kind))
    };
    if !has(ROTATION_TOPIC, ProjectType::RotationEvent) {
        let names: Vec<&str> = info.topics.iter().map(|t| t.name.as_str()).collect();
        return Err(OfflineError::Refused(format!(
            "{}: no {ROTATION_TOPIC} topic of type {} to render (found {}); record the world's \
             rotation events",
            info.path.display(),
            ProjectType::RotationEvent.type_name(),
            if names.is_empty() {
                "no topics".to_owned()
            } else {
                names.join(", ")
            }
        )));
    }
    let has_regions = has(PUSH_CHOICE_TOPIC, ProjectType::PushChoice);

    let mut collect = Collect::default();
    // The region each agent chose per (episode, step).
    let mut choices: HashMap<(u32, u32, u32), u8> = HashMap::new();
    let (mut repeated, mut invalid) = (0u64, 0u64);
    for (index, item) in reader.messages().enumerate() {
        let message = item?;
        let decode_failure = |err: boxpush_msgs::MsgError| {
            OfflineError::Refused(format!(
                "{}: does not decode: {err}",
                locate(&message, index as u64)
            ))
        };
        match message.project_type {
            Some(ProjectType::RotationEvent) if &*message.topic == ROTATION_TOPIC => {
                let event: RotationEvent = from_cdr(&message.data).map_err(decode_failure)?;
                let added = collect.add(RenderStep {
                    episode: event.episode,
                    step: event.step,
                    centre_m: (event.box_x_m, event.box_y_m),
                    heading_deg: event.heading_deg,
                    rotation_deg: event.rotation_deg,
                    collided: event.collided,
                    agents_per_region: None,
                });
                repeated += u64::from(!added);
            }
            Some(ProjectType::PushChoice) if &*message.topic == PUSH_CHOICE_TOPIC => {
                let choice: PushChoice = from_cdr(&message.data).map_err(decode_failure)?;
                if choice.region_is_valid() {
                    choices
                        .entry((choice.episode, choice.step, choice.agent_id))
                        .or_insert(choice.region);
                } else {
                    invalid += 1;
                }
            }
            _ => {}
        }
    }
    let mut episodes = collect.into_episodes();
    if episodes.is_empty() {
        return Err(OfflineError::Refused(format!(
            "{}: the {ROTATION_TOPIC} topic has no messages: nothing to render",
            info.path.display()
        )));
    }
    if has_regions {
        count_regions(&mut episodes, &choices);
    }
    let notes = bag_notes(has_regions, repeated, invalid);
    Ok(Recording {
        episodes,
        has_regions,
        notes,
    })
}

/// Puts on each step how many agents chose each region.
fn count_regions(episodes: &mut [Episode], choices: &HashMap<(u32, u32, u32), u8>) {
    let mut counts: HashMap<(u32, u32), [u32; 6]> = HashMap::new();
    for (&(episode, step, _), &region) in choices {
        counts.entry((episode, step)).or_default()[usize::from(region - 1)] += 1;
    }
    for step in episodes.iter_mut().flat_map(|e| e.steps.iter_mut()) {
        step.agents_per_region = Some(
            counts
                .get(&(step.episode, step.step))
                .copied()
                .unwrap_or_default(),
        );
    }
}

/// What the bag lacked or held twice, which the render goes on without.
fn bag_notes(has_regions: bool, repeated: u64, invalid: u64) -> Vec<String> {
    let mut notes = Vec::new();
    if !has_regions {
        notes.push(format!(
            "the bag has no {PUSH_CHOICE_TOPIC} topic, so no regions are drawn"
        ));
    }
    if repeated > 0 {
        notes.push(format!(
            "{repeated} repeated rotation events (same episode and step) drawn once"
        ));
    }
    if invalid > 0 {
        notes.push(format!(
            "{invalid} push choices with a region outside 1..=6 left out"
        ));
    }
    notes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(episode: u32, step: u32) -> RenderStep {
        RenderStep {
            episode,
            step,
            centre_m: (0.0, 0.0),
            heading_deg: 0.0,
            rotation_deg: 0.0,
            collided: false,
            agents_per_region: None,
        }
    }

    #[test]
    fn episodes_keep_their_first_order_and_steps_their_number_order() {
        let mut collect = Collect::default();
        for (e, s) in [(3, 1), (1, 0), (3, 0), (1, 1)] {
            assert!(collect.add(step(e, s)));
        }
        assert!(!collect.add(step(3, 1)), "a repeated step is refused");
        let episodes = collect.into_episodes();
        let shape: Vec<(u32, Vec<u32>)> = episodes
            .iter()
            .map(|e| (e.number, e.steps.iter().map(|s| s.step).collect()))
            .collect();
        assert_eq!(shape, vec![(3, vec![0, 1]), (1, vec![0, 1])]);
    }

    #[test]
    fn each_agent_counts_once_in_the_region_it_chose() {
        let mut episodes = vec![Episode {
            number: 0,
            steps: vec![step(0, 0), step(0, 1)],
        }];
        let choices = HashMap::from([((0, 0, 0), 1u8), ((0, 0, 1), 1), ((0, 0, 2), 6)]);
        count_regions(&mut episodes, &choices);
        assert_eq!(
            episodes[0].steps[0].agents_per_region,
            Some([2, 0, 0, 0, 0, 1])
        );
        assert_eq!(episodes[0].steps[1].agents_per_region, Some([0; 6]));
    }
}
