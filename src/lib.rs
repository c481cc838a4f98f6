//! The `boxpush` command line as a library, so that its three programs share one copy of it:
//! `boxpush` (every subcommand, `src/main.rs`), `boxpush-node` (the ROS 2 nodes alone, which
//! `launch` starts, `src/bin/boxpush-node.rs`) and `boxpush-bench` (the throughput
//! benchmarks, `src/bin/boxpush-bench.rs`, over `src/bench/`, which the CLI never imports). A program links only the code its `main` can
//! reach: only `boxpush-bench` links libtorch, the yardstick of its update benchmark
//! (`readelf -d target/release/boxpush` lists no `libtorch*`).
//!
//! Exit status of both: 0 on success, 1 when the work failed, 2 when the arguments or the
//! config are invalid (nothing is written in that case), 3 when a ROS 2 node never came up
//! (`launch`'s start-up watchdog; nothing ran, so running again is safe).

mod bench;
mod cli;

pub use bench::{provide_sgemm, run_bench, Sgemm, SgemmMaker, GEMM_CALLS, GEMM_SIZE};
pub use cli::{run, run_node, Failure};
