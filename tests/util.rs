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

/// A finished run's stdout, after asserting that it succeeded (its streams in the
/// failure message otherwise).
pub fn ok(output: &Output) -> String {
    assert!(
        output.status.success(),
        "status {:?}\nstdout: {}\nstderr: {}",
        output.status.code(),
        text(&output.stdout),
        text(&output.stderr)
    );
    text(&output.stdout)
}

/// Writes `config/reconstruction.yaml` with one line replaced into `dir`, returning
/// the new file's path. Panics if `from` is not in the file, so a test can
/// never silently check an unmodified config.
pub fn strong_config_with(dir: &Path, from: &str, to: &str) -> PathBuf {
    strong_config_edited(dir, "bad.yaml", &[(from, to)])
}

/// Writes `config/reconstruction.yaml` with each `(from, to)` replaced once into `dir/name`,
/// returning its path. Panics if a `from` is not in the file.
pub fn strong_config_edited(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text =
        std::fs::read_to_string(config("reconstruction.yaml")).expect("reconstruction.yaml");
    for (from, to) in edits {
        assert!(
            text.contains(from),
            "`{from}` is not in reconstruction.yaml"
        );
        text = text.replacen(from, to, 1);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write config");
    path
}
