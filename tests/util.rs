//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The checkout's root, where `config/` lives.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A path under `config/`.
pub fn config(name: &str) -> PathBuf {
    root().join("config").join(name)
}

/// Runs the built `boxpush` binary with `args` in `cwd`.
pub fn boxpush(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_boxpush"))
        .args(args)
        .current_dir(cwd)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the boxpush binary runs")
}

/// The text of a stream, for assertions and failure messages.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Writes `config/strong.yaml` with one line replaced into `dir`, returning
/// the new file's path. Panics if `from` is not in the file, so a test can
/// never silently check an unmodified config.
pub fn strong_config_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    let original = std::fs::read_to_string(config("strong.yaml")).expect("strong.yaml");
    assert!(original.contains(from), "`{from}` is not in strong.yaml");
    let path = dir.join("bad.yaml");
    std::fs::write(&path, original.replacen(from, to, 1)).expect("write config");
    path
}
