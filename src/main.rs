//! `boxpush`: the command-line program. It parses arguments, resolves config
//! files, seeds and paths, and hands the work to the node libraries under
//! `nodes/`. It holds no world, learning or analysis logic of its own.
//!
//! Exit status: 0 on success, 1 when the work failed, 2 when the arguments or
//! the config are invalid (nothing is written in that case), 3 when a ROS 2 node
//! never came up (`launch`'s start-up watchdog; nothing ran, so running again is
//! safe).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Before anything starts libtorch or a second thread (see the cpu module).
    boxpush_agent::cpu::pin_kernels();
    boxpush_agent::cpu::keep_freed_memory();
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("boxpush: error: {:#}", failure.error);
            ExitCode::from(failure.exit_code())
        }
    }
}
