//! `boxpush field`: the task picture.

use crate::util::{boxpush, text};

#[test]
fn draws_the_default_field_with_its_gaps() {
    let dir = tempfile::tempdir().expect("tempdir");
    let output = boxpush(
        dir.path(),
        &["field", "--sensing", "--out", "pics/field.png"],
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
