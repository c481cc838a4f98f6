//! `boxpush field`: the task picture, of the authors' world (the default)
//! and of the reconstruction.

use crate::util::{boxpush, config, text};

#[test]
fn draws_the_default_field_of_the_authors_world() {
    let dir = tempfile::tempdir().expect("tempdir");
    let output = boxpush(dir.path(), &["field", "--out", "pics/field.png"]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(
        stdout.contains(
            "the authors' world at 0.01 m per px: box 60 x 150 px, obstacle radius 15 px"
        ),
        "{stdout}"
    );
    let bytes = std::fs::read(dir.path().join("pics/field.png")).expect("png");
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));

    // The authors' state has no sensing cells to draw: refused, naming why.
    let output = boxpush(dir.path(), &["field", "--sensing", "--out", "pics/s.png"]);
    assert!(!output.status.success());
    let stderr = text(&output.stderr);
    assert!(stderr.contains("model is authors"), "{stderr}");
    assert!(!dir.path().join("pics/s.png").exists());
}

#[test]
fn draws_the_reconstruction_with_its_gaps() {
    let dir = tempfile::tempdir().expect("tempdir");
    let recon = config("reconstruction.yaml");
    let output = boxpush(
        dir.path(),
        &[
            "field",
            "--config",
            recon.to_str().expect("utf-8"),
            "--sensing",
            "--out",
            "pics/field.png",
        ],
    );
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(
        stdout.contains("gaps 3 m and 3 m, box long side 4 m"),
        "{stdout}"
    );
    let bytes = std::fs::read(dir.path().join("pics/field.png")).expect("png");
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
}
