//! A team size's scores over its seeds: the mean, its Wilson 95 % interval over the
//! number of seeds (docs/sweep.md), the spread and how many seeds trained.

use boxpush_analyst::wilson_interval;
use serde::Serialize;

use crate::folder::{Cells, Manifest};

/// A team size's scores over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct SizeSummary {
    /// Team size.
    pub team_size: usize,
    /// Seeds scored.
    pub seeds: usize,
    /// Mean score over the seeds.
    pub mean_score: f64,
    /// Lower end of the mean's Wilson 95 % interval over the seeds.
    pub ci95_low: f64,
    /// Upper end of that interval.
    pub ci95_high: f64,
    /// Seeds whose score reached the config's trainer.success_score.
    pub seeds_trained: usize,
    /// The lowest seed score.
    pub min_score: f64,
    /// The highest seed score.
    pub max_score: f64,
    /// Every seed's score, seeds ascending.
    #[serde(skip)]
    pub seed_scores: Vec<f64>,
}

/// The summary of each team size of `grid`, ascending, over the cells it has.
pub fn summarise(grid: &Manifest, cells: &Cells) -> Vec<SizeSummary> {
    grid.teams
        .iter()
        .map(|&team| {
            let of_size: Vec<_> = grid
                .seeds
                .iter()
                .filter_map(|&seed| cells.get(&(team, seed)))
                .collect();
            let scores: Vec<f64> = of_size.iter().map(|c| c.score).collect();
            let trained = of_size.iter().filter(|c| c.trained).count();
            let mean = scores.iter().sum::<f64>() / scores.len().max(1) as f64;
            let (low, high) = wilson_interval(mean, scores.len() as u64);
            SizeSummary {
                team_size: team,
                seeds: scores.len(),
                mean_score: mean,
                ci95_low: low,
                ci95_high: high,
                seeds_trained: trained,
                min_score: scores.iter().copied().fold(f64::INFINITY, f64::min),
                max_score: scores.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                seed_scores: scores,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::folder::tests::{cell, grid};

    #[test]
    fn a_size_is_summarised_over_its_seeds() {
        let mut cells = Cells::new();
        for (seed, score) in [(0, 0.25), (1, 0.75)] {
            cells.insert((2, seed), cell(2, seed, score));
        }
        cells.insert((3, 1), cell(3, 1, 1.0));
        let sizes = summarise(&grid(), &cells);
        assert_eq!(sizes.len(), 3);
        let two = &sizes[1];
        assert_eq!((two.team_size, two.seeds, two.seeds_trained), (2, 2, 1));
        assert_eq!(two.mean_score, 0.5);
        assert_eq!((two.min_score, two.max_score), (0.25, 0.75));
        assert_eq!(two.seed_scores, vec![0.25, 0.75]);
        assert_eq!((two.ci95_low, two.ci95_high), wilson_interval(0.5, 2));
        assert!(two.ci95_low < 0.5 && two.ci95_high > 0.5);
        assert_eq!((sizes[2].seeds, sizes[2].mean_score), (1, 1.0));
        // A size without cells has no seeds and a mean of 0, not NaN.
        assert_eq!((sizes[0].seeds, sizes[0].mean_score), (0, 0.0));
    }
}
