//! Value checks that the YAML types alone cannot express. Each failure names
//! the dotted key a user has to edit.

use boxpush_analyst::action_map::region_key;
use boxpush_analyst::{ActionMapError, LearningRegion};
use boxpush_box_world::geometry::box_rect;
use boxpush_box_world::{BoxWorld, WorldError, WorldModel, WorldParams};
use nalgebra::Point2;

use crate::TaskConfig;

/// The first invalid value found.
pub(crate) struct Invalid {
    pub key: String,
    pub reason: String,
}

type Check = Result<(), Invalid>;

fn invalid(key: &str, reason: impl Into<String>) -> Invalid {
    Invalid {
        key: key.to_owned(),
        reason: reason.into(),
    }
}

fn positive(key: &str, value: f64) -> Check {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            key,
            format!("must be a positive number, got {value}"),
        ))
    }
}

fn non_negative(key: &str, value: f64) -> Check {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, format!("must be zero or more, got {value}")))
    }
}

fn at_least<T: PartialOrd + std::fmt::Display>(key: &str, value: T, min: T) -> Check {
    if value >= min {
        Ok(())
    } else {
        Err(invalid(key, format!("must be at least {min}, got {value}")))
    }
}

fn probability(key: &str, value: f64) -> Check {
    if (0.0..=1.0).contains(&value) {
        Ok(())
    } else {
        Err(invalid(key, format!("must be within [0, 1], got {value}")))
    }
}

/// True when `value` is an integer multiple of `unit` (up to rounding of
/// decimal inputs such as 7.5 / 2.5).
pub(crate) fn is_multiple(value: f64, unit: f64) -> bool {
    let ratio = value / unit;
    (ratio - ratio.round()).abs() <= 1e-9 * ratio.abs().max(1.0)
}

pub(crate) fn check(config: &TaskConfig) -> Check {
    check_world(config)?;
    check_agent(config)?;
    check_trainer(config)?;
    check_analyst(config)
}

fn check_world(config: &TaskConfig) -> Check {
    const W: &str = "box_world.ros__parameters";
    let world = config.world();
    let key = |name: &str| format!("{W}.{name}");
    match world.model {
        WorldModel::Reconstruction => check_reconstruction(world)?,
        WorldModel::Authors => check_authors(world)?,
    }
    at_least(
        &key("lockstep.choice_timeout_ms"),
        world.lockstep.choice_timeout_ms,
        1,
    )?;
    non_negative(
        &key("lockstep.startup_timeout_s"),
        world.lockstep.startup_timeout_s,
    )?;

    // Backstop: whatever the checks above let through, the world itself must
    // accept, so a config that loads can always be run.
    BoxWorld::new(world.clone(), 1, 0)
        .map(drop)
        .map_err(|refused| invalid(W, refused.to_string()))
}

/// The authors' world checks its own numbers and names the key of the first
/// bad one (`authors.box.depth_px`); the rest is what it cannot judge alone.
fn check_authors(world: &WorldParams) -> Check {
    const W: &str = "box_world.ros__parameters";
    let key = |name: &str| format!("{W}.{name}");
    let authors = &world.authors;
    at_least(&key("authors.max_steps"), authors.max_steps, 1)?;
    if authors.walls_px.is_empty() {
        return Err(invalid(
            &key("authors.walls_px"),
            "needs at least one wall: the walls are what the box collides with",
        ));
    }
    if !is_multiple(360.0, authors.push.unit_rotation_deg) {
        return Err(invalid(
            &key("authors.push.unit_rotation_deg"),
            format!("must divide 360, got {}", authors.push.unit_rotation_deg),
        ));
    }
    BoxWorld::new(world.clone(), 1, 0)
        .map(drop)
        .map_err(|refused| match refused {
            WorldError::InvalidNumber { name, .. } => invalid(&key(name), refused.to_string()),
            WorldError::StartHeadingNotMultiple { .. } => {
                invalid(&key("authors.box.start_heading_deg"), refused.to_string())
            }
            WorldError::StartPoseCollides { .. } | WorldError::StartsAtFinish { .. } => {
                invalid(&key("authors.box"), refused.to_string())
            }
            WorldError::WallChain(why) => invalid(&key("authors.wall_chain"), why),
            other => invalid(&key("authors"), other.to_string()),
        })
}

fn check_reconstruction(world: &WorldParams) -> Check {
    const W: &str = "box_world.ros__parameters";
    let key = |name: &str| format!("{W}.{name}");

    positive(&key("field.width_m"), world.field.width_m)?;
    positive(&key("field.height_m"), world.field.height_m)?;
    let (width, height) = (world.field.width_m, world.field.height_m);

    let disc = &world.obstacle;
    positive(&key("obstacle.radius_m"), disc.radius_m)?;
    for (name, centre, extent) in [
        ("obstacle.centre_x_m", disc.centre_x_m, width),
        ("obstacle.centre_y_m", disc.centre_y_m, height),
    ] {
        if !(centre.is_finite()
            && centre - disc.radius_m >= 0.0
            && centre + disc.radius_m <= extent)
        {
            return Err(invalid(
                &key(name),
                format!(
                    "the obstacle (centre ({}, {}), radius {}) lies outside the {width} x {height} field",
                    disc.centre_x_m, disc.centre_y_m, disc.radius_m
                ),
            ));
        }
    }

    let push = &world.push;
    positive(&key("push.unit_rotation_deg"), push.unit_rotation_deg)?;
    if !is_multiple(360.0, push.unit_rotation_deg) {
        return Err(invalid(
            &key("push.unit_rotation_deg"),
            format!("must divide 360, got {}", push.unit_rotation_deg),
        ));
    }
    positive(&key("push.translation_m"), push.translation_m)?;
    if !(1..=3).contains(&push.ring_moves_per_step) {
        return Err(invalid(
            &key("push.ring_moves_per_step"),
            format!(
                "must be 1, 2 or 3 (3 reaches any region), got {}",
                push.ring_moves_per_step
            ),
        ));
    }

    let body = &world.box_;
    positive(&key("box.width_m"), body.width_m)?;
    positive(&key("box.length_m"), body.length_m)?;
    if !body.start_heading_deg.is_finite()
        || !is_multiple(body.start_heading_deg, push.unit_rotation_deg)
    {
        return Err(invalid(
            &key("box.start_heading_deg"),
            format!(
                "must be a multiple of push.unit_rotation_deg ({}), got {}",
                push.unit_rotation_deg, body.start_heading_deg
            ),
        ));
    }
    for (name, value, extent) in [
        ("box.start_x_m", body.start_x_m, width),
        ("box.start_y_m", body.start_y_m, height),
    ] {
        if !(value.is_finite() && value > 0.0 && value < extent) {
            return Err(invalid(
                &key(name),
                format!("the box must start inside the {width} x {height} field, got {value}"),
            ));
        }
    }
    start_pose_is_free(world).map_err(|reason| invalid(&key("box.start_x_m"), reason))?;

    let goal = &world.goal;
    if !(goal.finish_x_m.is_finite()
        && goal.finish_x_m > body.start_x_m
        && goal.finish_x_m <= width)
    {
        return Err(invalid(
            &key("goal.finish_x_m"),
            format!(
                "the finish line must lie between the box start ({}) and the field end ({width}), got {}",
                body.start_x_m, goal.finish_x_m
            ),
        ));
    }
    for (name, value, extent) in [
        ("goal.x_m", goal.x_m, width),
        ("goal.y_m", goal.y_m, height),
    ] {
        if !(value.is_finite() && (0.0..=extent).contains(&value)) {
            return Err(invalid(
                &key(name),
                format!("the goal point must lie inside the field, got {value}"),
            ));
        }
    }

    positive(&key("sensing.range_m"), world.sensing.range_m)?;
    at_least(&key("episode.max_steps"), world.episode.max_steps, 1)?;

    let reward = &world.reward;
    non_negative(&key("reward.w_distance"), reward.w_distance)?;
    non_negative(&key("reward.w_rotation"), reward.w_rotation)?;
    non_negative(&key("reward.w_collision"), reward.w_collision)?;
    non_negative(&key("reward.w_goal"), reward.w_goal)
}

fn check_agent(config: &TaskConfig) -> Check {
    const A: &str = "agent.ros__parameters.dqn";
    let dqn = config.dqn();
    let key = |name: &str| format!("{A}.{name}");
    if dqn.hidden_sizes.is_empty() {
        return Err(invalid(
            &key("hidden_sizes"),
            "needs at least one hidden layer",
        ));
    }
    for (layer, &width) in dqn.hidden_sizes.iter().enumerate() {
        at_least(&format!("{}[{layer}]", key("hidden_sizes")), width, 1)?;
    }
    positive(&key("learning_rate"), dqn.learning_rate)?;
    non_negative(&key("learning_rate_end"), dqn.learning_rate_end)?;
    if dqn.learning_rate_end > dqn.learning_rate {
        return Err(invalid(
            &key("learning_rate_end"),
            format!(
                "must not exceed learning_rate ({}), got {}",
                dqn.learning_rate, dqn.learning_rate_end
            ),
        ));
    }
    if !(0.0..1.0).contains(&dqn.gamma) {
        return Err(invalid(
            &key("gamma"),
            format!("must be within [0, 1), got {}", dqn.gamma),
        ));
    }
    positive(&key("huber_delta"), dqn.huber_delta)?;
    probability(&key("epsilon_start"), dqn.epsilon_start)?;
    probability(&key("epsilon_end"), dqn.epsilon_end)?;
    if dqn.epsilon_end > dqn.epsilon_start {
        return Err(invalid(
            &key("epsilon_end"),
            format!(
                "must not exceed epsilon_start ({}), got {}",
                dqn.epsilon_start, dqn.epsilon_end
            ),
        ));
    }
    at_least(&key("batch_size"), dqn.batch_size, 1)?;
    at_least(&key("replay_capacity"), dqn.replay_capacity, dqn.batch_size)?;
    at_least(&key("learning_starts"), dqn.learning_starts, dqn.batch_size)?;
    at_least(&key("train_every_steps"), dqn.train_every_steps, 1)?;
    at_least(&key("target_update_steps"), dqn.target_update_steps, 1)
}

fn check_trainer(config: &TaskConfig) -> Check {
    const T: &str = "trainer.ros__parameters";
    let trainer = config.trainer();
    let key = |name: &str| format!("{T}.{name}");
    at_least(&key("team_size"), trainer.team_size, 1)?;
    at_least(&key("episodes"), trainer.episodes, 1)?;
    at_least(&key("seeds"), trainer.seeds, 1)?;
    at_least(
        &key("checkpoint_every_episodes"),
        trainer.checkpoint_every_episodes,
        1,
    )?;
    probability(&key("success_score"), trainer.success_score)
}

fn check_analyst(config: &TaskConfig) -> Check {
    const E: &str = "analyst.ros__parameters.entropy";
    let entropy = config.entropy();
    let key = |name: &str| format!("{E}.{name}");
    at_least(&key("max_team_size"), entropy.max_team_size, 1)?;
    at_least(&key("monte_carlo_samples"), entropy.monte_carlo_samples, 1)?;
    non_negative(&key("paper_threshold_deg"), entropy.paper_threshold_deg)?;
    let unit = config.world().unit_rotation_deg();
    if !is_multiple(entropy.paper_threshold_deg, unit) {
        return Err(invalid(
            &key("paper_threshold_deg"),
            format!(
                "must be a multiple of the world's unit rotation ({unit} deg), got {}",
                entropy.paper_threshold_deg
            ),
        ));
    }
    check_action_map(config)
}

fn check_action_map(config: &TaskConfig) -> Check {
    const M: &str = "analyst.ros__parameters.action_map";
    let action_map = config.action_map();
    positive(
        &format!("{M}.min_count_per_run"),
        action_map.min_count_per_run,
    )?;
    let (width_m, height_m) = config.world().field_size_m();
    // The analyst's own check, so a region the config accepts is one the
    // analysis accepts; only the error is reshaped to name the key.
    LearningRegion::new(&action_map.learning_region, width_m, height_m)
        .map(drop)
        .map_err(|error| match error {
            ActionMapError::Region {
                shape,
                field,
                reason,
            } => invalid(
                &format!("{M}.{}", region_key(shape.as_deref(), &field)),
                reason,
            ),
            other => invalid(&format!("{M}.learning_region"), other.to_string()),
        })
}

/// The box must start clear of the obstacle and the walls, or no episode
/// could ever make a legal move.
fn start_pose_is_free(world: &WorldParams) -> Result<(), String> {
    let body = &world.box_;
    let rect = box_rect(body, body.start_x_m, body.start_y_m, body.start_heading_deg);
    let disc = &world.obstacle;
    if rect.hits_disc(
        &Point2::new(disc.centre_x_m, disc.centre_y_m),
        disc.radius_m,
    ) {
        return Err(format!(
            "the box starts inside the obstacle: a {} x {} box at ({}, {}) overlaps the disc at ({}, {}) of radius {}",
            body.width_m, body.length_m, body.start_x_m, body.start_y_m,
            disc.centre_x_m, disc.centre_y_m, disc.radius_m
        ));
    }
    if rect.hits_walls(&world.field) {
        return Err(format!(
            "the box starts touching a wall: a {} x {} box at ({}, {}), heading {} deg, reaches outside the field",
            body.width_m, body.length_m, body.start_x_m, body.start_y_m, body.start_heading_deg
        ));
    }
    Ok(())
}
