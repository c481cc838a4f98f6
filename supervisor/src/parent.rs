//! The child's side: dying with the supervisor that started it.

use nix::sys::prctl::set_pdeathsig;
use nix::sys::signal::{raise, Signal};
use nix::unistd::{getppid, Pid};

/// The environment variable in which a supervisor names itself (its pid) to the
/// processes it starts.
pub const PARENT_PID_ENV: &str = "BOXPUSH_SUPERVISOR_PID";

/// The signal a child gets when its supervisor dies: SIGTERM, which a boxpush process
/// answers as it answers the supervisor's own stop, finishing its files.
const PARENT_DEATH_SIGNAL: Signal = Signal::SIGTERM;

/// When a supervisor started this process ([`PARENT_PID_ENV`] is set), asks the kernel
/// for SIGTERM when that supervisor dies (`PR_SET_PDEATHSIG`), however it dies, SIGKILL
/// included; and if it is gone already (this process was re-parented before it could
/// ask), raises SIGTERM now. Removes the variable, so that a process this one starts
/// does not take this one's supervisor for its own.
///
/// Call it first in `main`, before any thread starts (the environment is changed), and
/// before SIGTERM is handled, so that an early stop is the default one.
pub fn die_with_parent() -> nix::Result<()> {
    let Some(parent) = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|text| text.parse::<i32>().ok())
    else {
        return Ok(());
    };
    std::env::remove_var(PARENT_PID_ENV);
    set_pdeathsig(PARENT_DEATH_SIGNAL)?;
    if getppid() != Pid::from_raw(parent) {
        raise(PARENT_DEATH_SIGNAL)?;
    }
    Ok(())
}
