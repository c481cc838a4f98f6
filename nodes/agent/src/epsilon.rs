//! Epsilon-greedy exploration with a linear schedule over episodes, or over
//! environment steps after a random warm-up.
//!
//! Every agent follows the same schedule, but draws its exploration coin
//! flips and its random actions from its own generator, so agents explore
//! independently of each other.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::network::NUM_ACTIONS;
use crate::DqnConfig;

/// `start` at `t = 0`, moving linearly to `end` at `t = duration`, then
/// staying there (cleanrl's `linear_schedule`).
pub fn linear_schedule(start: f64, end: f64, duration: u32, t: u64) -> f64 {
    if duration == 0 {
        return end;
    }
    let slope = (end - start) / f64::from(duration);
    (start + slope * t as f64)
        .max(start.min(end))
        .min(start.max(end))
}

/// The exploration rate of episode `episode` (0-based).
pub fn epsilon(config: &DqnConfig, episode: u64) -> f64 {
    linear_schedule(
        config.epsilon_start,
        config.epsilon_end,
        config.epsilon_decay_episodes,
        episode,
    )
}

/// The exploration rate of a seed's environment step `step` (0-based, over
/// all its worlds) when `config` decays epsilon per step; `None` when it
/// decays per episode ([`epsilon`]). During the first `random_steps` it
/// is 1 (every action random); then, as in the authors' `Boxer.py`, each
/// step first lowers it by `(start - end) / epsilon_decay_steps`, down to
/// `end`.
pub fn epsilon_at_step(config: &DqnConfig, step: u64) -> Option<f64> {
    if config.epsilon_decay_steps == 0 {
        return None;
    }
    let warmup = u64::from(config.random_steps);
    Some(if step < warmup {
        1.0
    } else {
        linear_schedule(
            config.epsilon_start,
            config.epsilon_end,
            config.epsilon_decay_steps,
            step - warmup + 1,
        )
    })
}

/// An agent's action: with probability `epsilon` a uniformly random region,
/// else `greedy`. Always draws the coin flip, and the random action only
/// when exploring.
pub fn epsilon_greedy(rng: &mut ChaCha8Rng, epsilon: f64, greedy: i64) -> i64 {
    if rng.random::<f64>() < epsilon {
        rng.random_range(0..NUM_ACTIONS)
    } else {
        greedy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::agent_rng;

    #[test]
    fn the_schedule_is_linear_then_flat() {
        assert_eq!(linear_schedule(1.0, 0.1, 10, 0), 1.0);
        assert!((linear_schedule(1.0, 0.1, 10, 5) - 0.55).abs() < 1e-12);
        assert!((linear_schedule(1.0, 0.1, 10, 10) - 0.1).abs() < 1e-12);
        assert!((linear_schedule(1.0, 0.1, 10, 1000) - 0.1).abs() < 1e-12);
        assert_eq!(linear_schedule(1.0, 0.1, 0, 0), 0.1);
    }

    #[test]
    fn the_step_schedule_is_random_then_linear_from_the_first_step_after_the_warmup() {
        let mut c = crate::test_support::tiny_config(true);
        assert_eq!(epsilon_at_step(&c, 0), None);
        c.epsilon_start = 1.0;
        c.epsilon_end = 0.005;
        c.epsilon_decay_steps = 100_000;
        c.random_steps = 2_000;
        assert_eq!(epsilon_at_step(&c, 0), Some(1.0));
        assert_eq!(epsilon_at_step(&c, 1_999), Some(1.0));
        // Step 2,000 is the first after the warm-up: one drop already.
        let drop = 0.995 / 100_000.0;
        let e = epsilon_at_step(&c, 2_000).unwrap();
        assert!((e - (1.0 - drop)).abs() < 1e-12, "{e}");
        let e = epsilon_at_step(&c, 2_000 + 49_999).unwrap();
        assert!((e - (1.0 - 50_000.0 * drop)).abs() < 1e-12, "{e}");
        let e = epsilon_at_step(&c, 2_000 + 99_999).unwrap();
        assert!((e - 0.005).abs() < 1e-12, "{e}");
        assert_eq!(epsilon_at_step(&c, 10_000_000), Some(0.005));
    }

    #[test]
    fn exploration_follows_epsilon() {
        let mut rng = agent_rng(0, 0);
        assert!((0..100).all(|_| epsilon_greedy(&mut rng, 0.0, 4) == 4));
        let explored = (0..6000)
            .map(|_| epsilon_greedy(&mut rng, 1.0, 4))
            .filter(|&a| a == 0)
            .count();
        // Uniform over 6 regions: about 1000 zeros.
        assert!((850..1150).contains(&explored), "{explored}");
    }
}
