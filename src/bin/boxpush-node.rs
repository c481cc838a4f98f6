//! `boxpush-node`: the world, recorder, analyst and frozen-agent nodes in a program that
//! loads no libtorch, so that a launch of many nodes starts quickly (see `boxpush-node
//! --help` and docs/profile.md).

use std::process::ExitCode;

fn main() -> ExitCode {
    // First, while this is the only thread: a process that `launch` or `predict` started
    // dies with it (boxpush_supervisor).
    if let Err(err) = boxpush_supervisor::die_with_parent() {
        eprintln!("boxpush-node: warning: cannot ask to stop with the parent process: {err}");
    }
    // The same process settings as `boxpush`, so a node behaves alike in either program;
    // pinning only sets variables (no libtorch is loaded here to read them).
    boxpush_agent::cpu::pin_kernels();
    boxpush_agent::cpu::keep_freed_memory();
    match boxpush::run_node() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("boxpush-node: error: {:#}", failure.error);
            ExitCode::from(failure.exit_code())
        }
    }
}
