//! CDR encoding with the 4-byte encapsulation header, as ROS 2 sends it and rosbag2 stores it.

use byteorder::{BigEndian, LittleEndian};

use crate::schema::RosMessage;

/// Encapsulation header of plain CDR, little-endian (`CDR_LE`), which [`to_cdr`] writes.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Encapsulation header of plain CDR, big-endian (`CDR_BE`), which [`from_cdr`] also reads.
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why a message could not be encoded or decoded. `type_name` is the ROS 2 type name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MsgError {
    /// The input is too short to hold the encapsulation header.
    #[error("{type_name}: {len}-byte CDR payload is shorter than the 4-byte encapsulation header")]
    MissingHeader {
        /// Type that was being decoded.
        type_name: String,
        /// Length of the input.
        len: usize,
    },
    /// The encapsulation header names a representation other than plain CDR.
    #[error(
        "{type_name}: unsupported CDR encapsulation {:02x} {:02x}: expected 00 01 (plain CDR, \
         little-endian) or 00 00 (plain CDR, big-endian)",
        id[0],
        id[1]
    )]
    UnsupportedEncapsulation {
        /// Type that was being decoded.
        type_name: String,
        /// The representation identifier found (the header's first two bytes).
        id: [u8; 2],
    },
    /// The input ended before the message did.
    #[error("{type_name}: CDR payload truncated: {body_len} bytes after the header are not a whole message")]
    Truncated {
        /// Type that was being decoded.
        type_name: String,
        /// Bytes after the header.
        body_len: usize,
    },
    /// The input is not a valid encoding of the type (e.g. a bool byte other than 0 or 1).
    #[error("{type_name}: invalid CDR payload: {reason}")]
    Invalid {
        /// Type that was being decoded.
        type_name: String,
        /// What was wrong.
        reason: String,
    },
    /// The value could not be encoded.
    #[error("{type_name}: cannot encode as CDR: {reason}")]
    Encode {
        /// Type that was being encoded.
        type_name: String,
        /// What went wrong.
        reason: String,
    },
}

/// Encodes `msg` as little-endian plain CDR, starting with the encapsulation header
/// `00 01 00 00`: the bytes a ROS 2 publisher sends and rosbag2 stores as a message payload.
/// Alignment counts from the first byte after the header; no padding follows the last field.
pub fn to_cdr<T: RosMessage>(msg: &T) -> Result<Vec<u8>, MsgError> {
    let mut bytes = Vec::with_capacity(64);
    bytes.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut bytes, msg).map_err(|err| {
        MsgError::Encode {
            type_name: T::ros_type_name(),
            reason: err.to_string(),
        }
    })?;
    Ok(bytes)
}

/// Decodes a CDR payload that starts with its encapsulation header: plain CDR little-endian
/// (`00 01`) or big-endian (`00 00`); the header's two option bytes are ignored, and so are
/// bytes after the message (padding). Never panics: malformed input gives an error.
pub fn from_cdr<T: RosMessage>(bytes: &[u8]) -> Result<T, MsgError> {
    let Some((header, body)) = bytes.split_first_chunk::<4>() else {
        return Err(MsgError::MissingHeader {
            type_name: T::ros_type_name(),
            len: bytes.len(),
        });
    };
    let decoded = match [header[0], header[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        id => {
            return Err(MsgError::UnsupportedEncapsulation {
                type_name: T::ros_type_name(),
                id,
            })
        }
    };
    match decoded {
        Ok((msg, _consumed)) => Ok(msg),
        Err(cdr_encoding::Error::Eof) => Err(MsgError::Truncated {
            type_name: T::ros_type_name(),
            body_len: body.len(),
        }),
        Err(err) => Err(MsgError::Invalid {
            type_name: T::ros_type_name(),
            reason: err.to_string(),
        }),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;
    use crate::{
        AgentDecision, BoxState, EntropyReport, EntropyRow, LockstepStatus, PushChoice,
        ResetWorldRequest, ResetWorldResponse, RotationEvent,
    };
    use std::fmt::Debug;

    fn box_state() -> BoxState {
        BoxState {
            episode: 12,
            step: 345,
            state: [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, -0.25],
            x_m: 0.1,
            y_m: -3.75,
            heading_deg: 135.0,
            reward: -0.01,
            done: true,
            success: false,
        }
    }

    fn entropy_report() -> EntropyReport {
        EntropyReport {
            unit_rotation_deg: 2.5,
            threshold_deg: 10.0,
            optimal_team_size: 4,
            episodes_analysed: u64::MAX - 1,
            rows: (1..=5)
                .map(|n| EntropyRow {
                    team_size: n,
                    total_entropy_bits: f64::from(n) * 0.1,
                    effective_entropy_bits: f64::from(n) * -0.5,
                    monte_carlo_effective_entropy_bits: 1.0 / f64::from(n),
                    monte_carlo_standard_error_bits: 1e-3,
                })
                .collect(),
        }
    }

    fn round_trip<T: RosMessage + PartialEq + Debug>(msg: &T) -> Vec<u8> {
        let bytes = to_cdr(msg).unwrap();
        assert_eq!(bytes[..4], CDR_LE_HEADER);
        assert_eq!(&from_cdr::<T>(&bytes).unwrap(), msg);
        // Decoding never looks past the message: padding after it is fine.
        let mut padded = bytes.clone();
        padded.extend_from_slice(&[0, 0, 0]);
        assert_eq!(&from_cdr::<T>(&padded).unwrap(), msg);
        bytes
    }

    /// Every proper prefix of a valid encoding is an error, never a panic (or a success).
    fn prefixes_fail<T: RosMessage + Debug>(bytes: &[u8]) {
        for len in 0..bytes.len() {
            let result = from_cdr::<T>(&bytes[..len]);
            assert!(result.is_err(), "{len}-byte prefix decoded: {result:?}");
            if len >= 4 {
                assert!(
                    matches!(result, Err(MsgError::Truncated { .. })),
                    "{len}: {result:?}"
                );
            }
        }
    }

    #[test]
    fn every_type_round_trips() {
        round_trip(&box_state());
        round_trip(&BoxState::default());
        round_trip(&PushChoice {
            agent_id: 9,
            episode: 1,
            step: 2,
            region: PushChoice::REGION_6,
        });
        round_trip(&RotationEvent {
            episode: 3,
            step: 4,
            rotation_deg: -7.5,
            box_x_m: 0.1,
            box_y_m: -3.75,
            heading_deg: 355.0,
            collided: true,
            team_size: 10,
            pushing_agents: 9,
        });
        round_trip(&AgentDecision {
            agent_id: 3,
            episode: 2,
            step: 17,
            q_values: [0.5, -1.25, 3.0, f64::MIN_POSITIVE, -0.0, 7.0],
            region: 6,
            explored: true,
            epsilon: 0.05,
        });
        round_trip(&LockstepStatus {
            episode: 4,
            step: 9,
            team_size: 10,
            absent_agents: vec![2, 7],
            steps_total: 1000,
            absent_total: 12,
            late_choices: 1,
            future_choices: 2,
            duplicate_choices: 3,
            invalid_region_choices: 4,
            unknown_agent_choices: 5,
        });
        round_trip(&entropy_report());
        round_trip(&EntropyReport::default());
        round_trip(&EntropyRow::default());
        round_trip(&ResetWorldRequest { seed: u64::MAX });
        round_trip(&ResetWorldResponse {
            accepted: true,
            episode: 77,
        });
    }

    #[test]
    fn push_choice_has_the_hand_computed_layout() {
        let msg = PushChoice {
            agent_id: 0x0403_0201,
            episode: 7,
            step: 0x1234,
            region: PushChoice::REGION_6,
        };
        #[rustfmt::skip]
        let expected = [
            0x00, 0x01, 0x00, 0x00, // encapsulation: CDR little-endian, options 0
            0x01, 0x02, 0x03, 0x04, // agent_id (uint32)
            0x07, 0x00, 0x00, 0x00, // episode (uint32)
            0x34, 0x12, 0x00, 0x00, // step (uint32)
            0x06,                   // region (uint8), no trailing padding
        ];
        assert_eq!(to_cdr(&msg).unwrap(), expected);
        assert_eq!(from_cdr::<PushChoice>(&expected).unwrap(), msg);
    }

    #[test]
    fn entropy_report_aligns_relative_to_the_end_of_the_header() {
        let msg = EntropyReport {
            unit_rotation_deg: 1.0,
            threshold_deg: 2.0,
            optimal_team_size: 3,
            episodes_analysed: 4,
            rows: vec![EntropyRow {
                team_size: 5,
                total_entropy_bits: 0.5,
                effective_entropy_bits: 0.25,
                monte_carlo_effective_entropy_bits: -2.0,
                monte_carlo_standard_error_bits: 0.125,
            }],
        };
        #[rustfmt::skip]
        let expected: Vec<u8> = [
            &[0x00, 0x01, 0x00, 0x00][..],                    // header
            &[0, 0, 0, 0, 0, 0, 0xf0, 0x3f],                  //  0: unit_rotation_deg 1.0
            &[0, 0, 0, 0, 0, 0, 0x00, 0x40],                  //  8: threshold_deg 2.0
            &[3, 0, 0, 0],                                    // 16: optimal_team_size
            &[0, 0, 0, 0],                                    // 20: padding to 8
            &[4, 0, 0, 0, 0, 0, 0, 0],                        // 24: episodes_analysed
            &[1, 0, 0, 0],                                    // 32: rows count
            &[5, 0, 0, 0],                                    // 36: rows[0].team_size
            &[0, 0, 0, 0, 0, 0, 0xe0, 0x3f],                  // 40: 0.5 (no padding)
            &[0, 0, 0, 0, 0, 0, 0xd0, 0x3f],                  // 48: 0.25
            &[0, 0, 0, 0, 0, 0, 0x00, 0xc0],                  // 56: -2.0
            &[0, 0, 0, 0, 0, 0, 0xc0, 0x3f],                  // 64: 0.125
        ]
        .concat();
        assert_eq!(to_cdr(&msg).unwrap(), expected);
        assert_eq!(from_cdr::<EntropyReport>(&expected).unwrap(), msg);
    }

    #[test]
    fn big_endian_payloads_decode() {
        let msg = box_state();
        let mut bytes = CDR_BE_HEADER.to_vec();
        bytes.extend(cdr_encoding::to_vec::<BoxState, BigEndian>(&msg).unwrap());
        assert_eq!(from_cdr::<BoxState>(&bytes).unwrap(), msg);
        let report = entropy_report();
        let mut bytes = CDR_BE_HEADER.to_vec();
        bytes.extend(cdr_encoding::to_vec::<EntropyReport, BigEndian>(&report).unwrap());
        assert_eq!(from_cdr::<EntropyReport>(&bytes).unwrap(), report);
    }

    #[test]
    fn truncated_input_is_an_error_never_a_panic() {
        prefixes_fail::<BoxState>(&to_cdr(&box_state()).unwrap());
        prefixes_fail::<EntropyReport>(&to_cdr(&entropy_report()).unwrap());
        prefixes_fail::<EntropyReport>(&to_cdr(&EntropyReport::default()).unwrap());
        prefixes_fail::<PushChoice>(&to_cdr(&PushChoice::default()).unwrap());
        prefixes_fail::<RotationEvent>(&to_cdr(&RotationEvent::default()).unwrap());
        prefixes_fail::<EntropyRow>(&to_cdr(&EntropyRow::default()).unwrap());
        prefixes_fail::<ResetWorldRequest>(&to_cdr(&ResetWorldRequest::default()).unwrap());
        prefixes_fail::<ResetWorldResponse>(&to_cdr(&ResetWorldResponse::default()).unwrap());
    }

    #[test]
    fn empty_and_short_input_lacks_a_header() {
        for len in 0..4 {
            assert_eq!(
                from_cdr::<PushChoice>(&[0u8; 4][..len]),
                Err(MsgError::MissingHeader {
                    type_name: "boxpush_msgs/msg/PushChoice".into(),
                    len
                })
            );
        }
    }

    #[test]
    fn other_encapsulations_are_rejected() {
        let mut bytes = to_cdr(&PushChoice::default()).unwrap();
        for id in [
            [0x00, 0x02],
            [0x00, 0x03],
            [0x00, 0x07],
            [0x01, 0x01],
            [0xff, 0xff],
        ] {
            bytes[..2].copy_from_slice(&id);
            let err = from_cdr::<PushChoice>(&bytes).unwrap_err();
            assert!(
                matches!(err, MsgError::UnsupportedEncapsulation { id: got, .. } if got == id),
                "{err}"
            );
            assert!(err.to_string().contains("PushChoice"), "{err}");
        }
    }

    #[test]
    fn invalid_bool_is_an_error() {
        let mut bytes = to_cdr(&ResetWorldResponse::default()).unwrap();
        bytes[4] = 2;
        let err = from_cdr::<ResetWorldResponse>(&bytes).unwrap_err();
        assert!(matches!(err, MsgError::Invalid { .. }), "{err}");
    }

    #[test]
    fn huge_sequence_count_fails_without_allocating_it() {
        let mut bytes = to_cdr(&EntropyReport::default()).unwrap();
        // The rows count sits at body offset 32.
        bytes[4 + 32..4 + 36].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = from_cdr::<EntropyReport>(&bytes).unwrap_err();
        assert!(matches!(err, MsgError::Truncated { .. }), "{err}");
    }

    #[test]
    fn garbage_is_an_error_or_a_value_never_a_panic() {
        // xorshift64: deterministic garbage without a dependency.
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for round in 0..2000 {
            let len = (next() % 120) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if round % 2 == 0 && len >= 2 {
                bytes[0] = 0;
                bytes[1] = (round / 2 % 2) as u8;
            }
            let _ = from_cdr::<BoxState>(&bytes);
            let _ = from_cdr::<PushChoice>(&bytes);
            let _ = from_cdr::<RotationEvent>(&bytes);
            let _ = from_cdr::<EntropyRow>(&bytes);
            let _ = from_cdr::<EntropyReport>(&bytes);
            let _ = from_cdr::<ResetWorldRequest>(&bytes);
            let _ = from_cdr::<ResetWorldResponse>(&bytes);
        }
    }
}
