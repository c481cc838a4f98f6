//! Rough step-rate measurement: a 10-agent team pushing from random regions
//! in the strong-agent world, on one core.
//!
//! `cargo run --release -p boxpush_box_world --example step_rate [steps]`
//!
//! Reports two rates: with actions drawn inside the loop from a ChaCha8
//! stream by `random_regions` and the whole outcome kept (`black_box(&out)`),
//! and with actions replayed from a pre-drawn table and only a few outcome
//! fields used (close to the world alone).

use std::hint::black_box;
use std::time::Instant;

use boxpush_box_world::params::*;
use boxpush_box_world::{random_regions, BoxWorld, Region};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const TEAM: usize = 10;

/// The numbers of `config/strong.yaml`.
fn strong() -> WorldParams {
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
        reward: RewardParams {
            w_distance: 1.0,
            w_rotation: 1.0,
            w_collision: 1.0,
            w_goal: 10.0,
        },
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: u64 = match std::env::args().nth(1) {
        Some(s) => s.parse()?,
        None => 20_000_000,
    };
    let mut world = BoxWorld::new(strong(), TEAM, 1)?;
    let mut rng = ChaCha8Rng::seed_from_u64(2);

    // Actions drawn in the loop.
    world.reset();
    let mut chosen = [Region::R1; TEAM];
    let (mut collisions, mut episodes) = (0u64, 0u64);
    let t = Instant::now();
    for _ in 0..steps {
        random_regions(&mut rng, &mut chosen);
        let out = world.step(&chosen)?;
        collisions += u64::from(out.collided);
        black_box(&out);
        if out.done {
            world.reset();
            episodes += 1;
        }
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "rng in loop: {steps} steps in {dt:.3} s = {:.2} M steps/s ({:.1} ns/step); {episodes} episodes, {:.1}% collided",
        steps as f64 / dt / 1e6,
        dt / steps as f64 * 1e9,
        100.0 * collisions as f64 / steps as f64
    );

    // Actions replayed from a table, so only the world is timed.
    let table: Vec<[Region; TEAM]> = (0..1 << 16)
        .map(|_| std::array::from_fn(|_| Region::ALL[rng.random_range(0..6)]))
        .collect();
    world.reset();
    let t = Instant::now();
    for i in 0..steps {
        let out = world.step(&table[(i as usize) & 0xffff])?;
        black_box((out.reward.total, out.observation[0], out.collided));
        if out.done {
            world.reset();
        }
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "pre-drawn:   {steps} steps in {dt:.3} s = {:.2} M steps/s ({:.1} ns/step)",
        steps as f64 / dt / 1e6,
        dt / steps as f64 * 1e9
    );
    Ok(())
}
