//! The brute-force sweep: every team size trained over many seeds, each cell's greedy
//! score summarised per size, and the prediction judged against that summary.
