//! The analyst's parameters (`entropy:`, `action_map:`): they live in the serde-only
//! `boxpush_params::analyst` and are re-exported here.

pub use boxpush_params::analyst::*;
