//! `boxpush`: the command-line program. It parses arguments, resolves config
//! files, seeds and paths, and hands the work to the node libraries under
//! `nodes/`. It holds no world, learning or analysis logic of its own, and links no
//! libtorch (the benchmarks, which do, are `boxpush-bench`). Exit statuses: see the
//! library's docs (`src/lib.rs`).

use std::process::ExitCode;

fn main() -> ExitCode {
    // First, while this is the only thread: a process that `launch` or `predict` started
    // dies with it (boxpush_supervisor).
    if let Err(err) = boxpush_supervisor::die_with_parent() {
        eprintln!("boxpush: warning: cannot ask to stop with the parent process: {err}");
    }
    // Before anything starts a second thread (see the cpu module).
    boxpush_agent::cpu::pin_kernels();
    boxpush_agent::cpu::keep_freed_memory();
    match boxpush::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("boxpush: error: {:#}", failure.error);
            ExitCode::from(failure.exit_code())
        }
    }
}
