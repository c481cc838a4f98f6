//! Epsilon-greedy exploration with a linear schedule over episodes.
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
