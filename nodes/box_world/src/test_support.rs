//! Helpers shared by the unit tests.

use crate::params::*;

/// The reconstruction's strong task, as `config/reconstruction.yaml` has it
/// (`WorldParams::default`, so the crate's tests need no config loader).
pub(crate) fn default_strong_params() -> WorldParams {
    WorldParams::default()
}
