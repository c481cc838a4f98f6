//! The `boxpush` command line as a library, so that its two programs share one copy of it:
//! `boxpush` (every subcommand, `src/main.rs`) and `boxpush-node` (the ROS 2 nodes that need
//! no libtorch, `src/bin/boxpush-node.rs`). A program links only the code its `main` can
//! reach, so `boxpush-node`, which never reaches a learner, does not load libtorch
//! (`readelf -d target/release/boxpush-node` lists no `libtorch*`).
//!
//! Exit status of both: 0 on success, 1 when the work failed, 2 when the arguments or the
//! config are invalid (nothing is written in that case), 3 when a ROS 2 node never came up
//! (`launch`'s start-up watchdog; nothing ran, so running again is safe).

mod cli;

pub use cli::bench::{provide_sgemm, Sgemm, SgemmMaker, GEMM_CALLS, GEMM_SIZE};
pub use cli::{run, run_node, Failure};
