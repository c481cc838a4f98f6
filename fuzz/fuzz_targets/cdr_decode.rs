//! Fuzzes boxpush_msgs' CDR decoding (`from_cdr`, what the recorder, the bag reader and the
//! analyst decode every payload with). The first byte picks the message type, the rest is
//! the payload, encapsulation header included. Decoding must never panic; what decodes must
//! encode again, and that encoding must decode to the same encoding (a fixed point).
#![no_main]

use boxpush_msgs::{
    from_cdr, to_cdr, AgentDecision, BoxState, EntropyReport, LockstepStatus, PushChoice,
    ResetWorldRequest, ResetWorldResponse, RosMessage, RotationEvent,
};
use libfuzzer_sys::fuzz_target;

fn check<T: RosMessage>(bytes: &[u8]) {
    let Ok(msg) = from_cdr::<T>(bytes) else {
        return;
    };
    let again = to_cdr(&msg).expect("a decoded message encodes");
    let back = from_cdr::<T>(&again).expect("our own encoding decodes");
    assert_eq!(to_cdr(&back).expect("encodes"), again, "not a fixed point");
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, payload)) = data.split_first() else {
        return;
    };
    match kind % 8 {
        0 => check::<BoxState>(payload),
        1 => check::<PushChoice>(payload),
        2 => check::<RotationEvent>(payload),
        3 => check::<EntropyReport>(payload),
        4 => check::<LockstepStatus>(payload),
        5 => check::<AgentDecision>(payload),
        6 => check::<ResetWorldRequest>(payload),
        _ => check::<ResetWorldResponse>(payload),
    }
});
