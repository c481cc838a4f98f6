//! The ROS domain id: which DDS domain a node joins. Nodes on different domains never see
//! each other, which is also how tests run side by side.

use crate::NodeError;

/// The largest DDS domain id: RTPS port numbers (7400 + 250 × domain + offsets) must fit in
/// 16 bits.
pub const MAX_DOMAIN_ID: u16 = 232;

/// Parses a domain id: an integer from 0 to [`MAX_DOMAIN_ID`].
pub fn parse_domain_id(text: &str) -> Result<u16, String> {
    let refuse = || format!("{text:?} is not an integer from 0 to {MAX_DOMAIN_ID}");
    let id: u16 = text.trim().parse().map_err(|_| refuse())?;
    if id > MAX_DOMAIN_ID {
        return Err(refuse());
    }
    Ok(id)
}

/// The domain id from the environment, as rcl reads it: `ROS_DOMAIN_ID` if set and not
/// empty, else 0.
pub fn domain_id_from_env() -> Result<u16, NodeError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(value) if value.trim().is_empty() => Ok(0),
        Ok(value) => {
            parse_domain_id(&value).map_err(|reason| NodeError::InvalidDomainId { value, reason })
        }
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(std::env::VarError::NotUnicode(value)) => Err(NodeError::InvalidDomainId {
            value: value.to_string_lossy().into_owned(),
            reason: "not UTF-8".to_owned(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_ids_are_checked() {
        assert_eq!(parse_domain_id("0"), Ok(0));
        assert_eq!(parse_domain_id(" 232 "), Ok(232));
        for bad in ["233", "-1", "", "seven", "1.5"] {
            assert!(parse_domain_id(bad).is_err(), "{bad}");
        }
    }
}
