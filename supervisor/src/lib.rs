//! Child processes that die with their parent and pass on SIGINT and SIGTERM: the one
//! supervisor behind `launch` (a team of node processes) and `predict` (one phase at a
//! time).
//!
//! A child runs in a process group of its own, so a terminal's Ctrl-C reaches it once,
//! through its supervisor ([`Child::signal`], which sends with `kill(2)`). It dies with
//! its supervisor through `PR_SET_PDEATHSIG`, which the child asks for itself at start
//! ([`die_with_parent`], in each program's `main`): the supervisor names itself in the
//! child's environment ([`PARENT_PID_ENV`]), and a child whose supervisor is already
//! gone by then stops at once. Nothing polls for a parent.

mod child;
mod parent;

pub use child::{describe, stop_all, Child, SpawnError, Waited};
pub use nix::sys::signal::Signal;
pub use parent::{die_with_parent, PARENT_PID_ENV};
