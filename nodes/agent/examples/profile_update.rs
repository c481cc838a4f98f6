//! Scratch: does a state's Q-value depend on what else is in the batch?
#![allow(missing_docs, clippy::unwrap_used)]
use boxpush_agent::{rng::team_rngs, DqnConfig, TeamQNetwork};

fn main() {
    tch::set_num_threads(1);
    let config = DqnConfig { hidden_sizes: vec![64, 64], dueling: true, learning_rate: 1e-3, gamma: 0.95, huber_delta: 1.0,
        epsilon_start: 1.0, epsilon_end: 0.05, epsilon_decay_episodes: 300, replay_capacity: 50000, batch_size: 32,
        learning_starts: 500, train_every_steps: 1, target_update_steps: 250 };
    let net = TeamQNetwork::new_random(&config, &mut team_rngs(0, 10), false);
    let mut differ = 0; let mut maxd = 0.0f64; let mut contig = 0; let mut pos = 0;
    for k in 0..200 {
        let s: Vec<f32> = (0..9).map(|j| (((k * 13 + j * 7) % 17) as f32 / 8.0) - 1.0).collect();
        let q1 = tch::no_grad(|| net.q_values(&tch::Tensor::from_slice(&s).view([1, 1, 9]).expand([10, 1, 9], false)));
        for b in [2usize, 3, 8, 16, 32] {
            let mut many = Vec::new();
            for r in 0..b { if r == b - 1 { many.extend_from_slice(&s) } else { many.extend((0..9).map(|j| ((r + j) % 5) as f32 / 5.0)) } }
            let qb = tch::no_grad(|| net.q_values(&tch::Tensor::from_slice(&many).view([1, b as i64, 9]).expand([10, b as i64, 9], false)));
            let last = qb.narrow(1, b as i64 - 1, 1);
            if !last.equal(&q1) { differ += 1; let d = (&last - &q1).abs().max().double_value(&[]); if d > maxd { maxd = d; } }
            let q8 = tch::no_grad(|| net.q_values(&tch::Tensor::from_slice(&many).view([1, b as i64, 9]).expand([10, b as i64, 9], false).contiguous()));
            if !q8.equal(&qb) { contig += 1; }
            if b >= 2 { let mut one = vec![0.5f32; 9]; one.extend_from_slice(&s); for r in 2..b { let _ = r; one.extend((0..9).map(|j| (j % 3) as f32)); }
              let qo = tch::no_grad(|| net.q_values(&tch::Tensor::from_slice(&one).view([1, b as i64, 9]).expand([10, b as i64, 9], false)));
              let qm = tch::no_grad(|| net.q_values(&tch::Tensor::from_slice(&many).view([1, b as i64, 9]).expand([10, b as i64, 9], false)));
              if !qo.narrow(1, 1, 1).equal(&qm.narrow(1, b as i64 - 1, 1)) && b == 2 { pos += 1; } }
        }
    }
    println!("{differ} of 1000 batch placements gave other bits than batch 1 (max diff {maxd:e}); contiguous vs expanded differ {contig}; b=2 row1 depends on other row {pos}");
}
