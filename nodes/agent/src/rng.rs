//! Every random number of a training run comes from its one root seed.
//!
//! Each consumer gets its own [`ChaCha8Rng`] *stream* of the root seed:
//! stream 0 draws the initial regions of the training episodes, stream
//! `1 + i` belongs to agent `i` (its initial weights, its exploration and its
//! minibatch indices). ChaCha streams of one seed are independent
//! generators, so agent `i` of seed `s` is `(s, i)`-derived without the
//! collisions of a plain `s + i` (which would give agent 1 of seed 0 the
//! numbers of agent 0 of seed 1, correlating the "independent" seeds).
//!
//! libtorch's own generator is never used: it is global to the process, so
//! seeds trained side by side on threads would share it.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The stream of the root seed that draws the training episodes' initial
/// regions.
pub const REGIONS_STREAM: u64 = 0;

/// The stream of agent `agent_index`.
pub fn agent_stream(agent_index: usize) -> u64 {
    1 + agent_index as u64
}

/// A generator on `stream` of `seed`, at its start.
pub fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// Agent `agent_index`'s generator for a run with root seed `seed`.
pub fn agent_rng(seed: u64, agent_index: usize) -> ChaCha8Rng {
    stream_rng(seed, agent_stream(agent_index))
}

/// The generators of a team of `team_size` agents, agent 0 first.
pub fn team_rngs(seed: u64, team_size: usize) -> Vec<ChaCha8Rng> {
    (0..team_size).map(|i| agent_rng(seed, i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn agents_and_seeds_never_share_a_stream() {
        let first = |mut rng: ChaCha8Rng| rng.next_u64();
        // The collision a plain `seed + agent` would make.
        assert_ne!(first(agent_rng(0, 1)), first(agent_rng(1, 0)));
        assert_ne!(first(agent_rng(0, 0)), first(agent_rng(0, 1)));
        assert_ne!(first(agent_rng(0, 0)), first(stream_rng(0, REGIONS_STREAM)));
        assert_eq!(first(agent_rng(5, 3)), first(agent_rng(5, 3)));
    }

    #[test]
    fn a_word_position_restores_a_stream() {
        let mut rng = agent_rng(9, 2);
        for _ in 0..37 {
            rng.next_u32();
        }
        let mut again = agent_rng(9, 2);
        again.set_word_pos(rng.get_word_pos());
        assert_eq!(rng.next_u64(), again.next_u64());
    }
}
