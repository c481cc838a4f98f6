//! Writes the fuzzers' seed corpus to `seeds/<target>/` (or the folder given): a valid CDR
//! encoding of every message type for `cdr_decode` (first byte: the type), and small bare
//! MCAP files in each chunk compression for `bag_reader`. scripts/fuzz runs it.

use std::path::{Path, PathBuf};

use boxpush_msgs::{
    to_cdr, AgentDecision, BoxState, EntropyReport, EntropyRow, LockstepStatus, PushChoice,
    ResetWorldRequest, ResetWorldResponse, RosMessage, RotationEvent, DIAGNOSTICS_TOPIC,
    PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_recorder::{BagWriter, ChunkCompression, WriterOptions};

fn cdr_seed<T: RosMessage>(dir: &Path, kind: u8, name: &str, msg: &T) {
    let mut bytes = vec![kind];
    bytes.extend(to_cdr(msg).expect("encodes"));
    std::fs::write(dir.join(format!("{name}.bin")), bytes).expect("write seed");
}

fn bag_seed(dir: &Path, name: &str, compression: ChunkCompression, chunk: u64) {
    let bag = dir.join(format!("{name}_bag"));
    let _ = std::fs::remove_dir_all(&bag);
    let mut writer = BagWriter::create(
        &bag,
        WriterOptions {
            compression,
            chunk_size_bytes: chunk,
            ..WriterOptions::default()
        },
    )
    .expect("create bag");
    let mut t = 1_704_067_200_000_000_000u64;
    for step in 0..12u32 {
        let state = BoxState {
            step,
            x_m: 4.0 + f64::from(step),
            done: step == 11,
            ..BoxState::default()
        };
        writer.write(STATE_TOPIC, t, &state).expect("write");
        t += 1000;
        let event = RotationEvent {
            step,
            rotation_deg: 5.0 * f64::from(step % 3),
            team_size: 2,
            pushing_agents: 2,
            ..RotationEvent::default()
        };
        writer.write(ROTATION_TOPIC, t, &event).expect("write");
        t += 1000;
        let choice = PushChoice {
            agent_id: step % 2,
            step,
            region: 1 + (step % 6) as u8,
            ..PushChoice::default()
        };
        writer.write(PUSH_CHOICE_TOPIC, t, &choice).expect("write");
        t += 1000;
    }
    let status = LockstepStatus {
        team_size: 2,
        absent_agents: vec![1],
        ..LockstepStatus::default()
    };
    writer.write(DIAGNOSTICS_TOPIC, t, &status).expect("write");
    writer.finish().expect("finish");
    let mcap = std::fs::read_dir(&bag)
        .expect("bag dir")
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("an mcap file");
    std::fs::copy(&mcap, dir.join(format!("{name}.mcap"))).expect("copy");
    std::fs::remove_dir_all(&bag).expect("clean up");
}

fn main() {
    let root = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("seeds"), PathBuf::from);
    let cdr = root.join("cdr_decode");
    let bags = root.join("bag_reader");
    std::fs::create_dir_all(&cdr).expect("mkdir");
    std::fs::create_dir_all(&bags).expect("mkdir");
    cdr_seed(
        &cdr,
        0,
        "box_state",
        &BoxState {
            episode: 3,
            step: 7,
            done: true,
            ..BoxState::default()
        },
    );
    cdr_seed(
        &cdr,
        1,
        "push_choice",
        &PushChoice {
            agent_id: 2,
            episode: 1,
            step: 9,
            region: 4,
        },
    );
    cdr_seed(
        &cdr,
        2,
        "rotation_event",
        &RotationEvent {
            rotation_deg: -10.0,
            team_size: 10,
            ..RotationEvent::default()
        },
    );
    cdr_seed(
        &cdr,
        3,
        "entropy_report",
        &EntropyReport {
            unit_rotation_deg: 5.0,
            rows: vec![EntropyRow {
                team_size: 1,
                total_entropy_bits: 1.0,
                ..EntropyRow::default()
            }],
            ..EntropyReport::default()
        },
    );
    cdr_seed(
        &cdr,
        4,
        "lockstep_status",
        &LockstepStatus {
            absent_agents: vec![0, 3],
            ..LockstepStatus::default()
        },
    );
    cdr_seed(
        &cdr,
        5,
        "agent_decision",
        &AgentDecision {
            region: 2,
            ..AgentDecision::default()
        },
    );
    cdr_seed(&cdr, 6, "reset_request", &ResetWorldRequest::default());
    cdr_seed(&cdr, 7, "reset_response", &ResetWorldResponse::default());
    bag_seed(&bags, "zstd", ChunkCompression::Zstd, 256);
    bag_seed(&bags, "lz4", ChunkCompression::Lz4, 512);
    bag_seed(&bags, "plain", ChunkCompression::None, 1 << 20);
    println!("seeds written to {}", root.display());
}
