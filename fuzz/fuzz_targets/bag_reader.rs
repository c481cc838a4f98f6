//! Fuzzes boxpush_recorder's bag reader on a bare `.mcap` file (our own bounds-checked MCAP
//! parser, chunk decompression, indexes, summary and CDR payloads): the input is written to
//! a file in a private temporary folder and opened strictly and with `partial`, and every
//! message read and decoded. It must never panic, only return errors.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use boxpush_recorder::{BagReader, ReadOptions};
use libfuzzer_sys::fuzz_target;

/// One file per fuzzing process, on tmpfs when there is one.
fn scratch() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let base = if std::path::Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let dir = base.join(format!("boxpush-fuzz-bag-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch folder");
        dir.join("input.mcap")
    })
}

fn read(options: ReadOptions) {
    let Ok(reader) = BagReader::open_with(scratch(), options) else {
        return;
    };
    let _ = reader.info().duration_ns();
    for message in reader.messages() {
        let Ok(message) = message else { break };
        let _ = message.decode();
    }
    let mut decoded = reader.decoded();
    for item in decoded.by_ref() {
        if item.is_err() && !options.partial {
            break;
        }
    }
    let _ = decoded.skipped_undecodable();
}

fuzz_target!(|data: &[u8]| {
    std::fs::write(scratch(), data).expect("write the input");
    read(ReadOptions::default());
    read(ReadOptions::partial());
});
