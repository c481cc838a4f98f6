//! The one integration-test binary of the `boxpush` program. Each module
//! drives the real `boxpush` executable as a user would.
//!
//! - `config_errors`: bad task configs are refused with file, key and reason,
//!   and nothing is written.
//! - `entropy_cli`: `boxpush entropy` tables, files and argument errors.
//! - `field_cli`: the field drawing.

mod util;

mod config_errors;
mod entropy_cli;
mod field_cli;
