//! `boxpush`: the command-line program. It parses arguments, resolves config
//! files, seeds and paths, and hands the work to the node libraries under
//! `nodes/`. It holds no world, learning or analysis logic of its own.
//!
//! Exit status: 0 on success, 1 when the work failed, 2 when the arguments or
//! the config are invalid (nothing is written in that case).

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                // RustDDS and ros2-client log every socket and match at info.
                .unwrap_or_else(|_| {
                    tracing_subscriber::EnvFilter::new("info,rustdds=warn,ros2_client=warn")
                }),
        )
        .with_writer(std::io::stderr)
        .init();
    match cli::run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("boxpush: error: {:#}", failure.error);
            ExitCode::from(failure.exit_code())
        }
    }
}
