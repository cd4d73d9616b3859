//! `ROS_DOMAIN_ID`, read strictly: the node, `apc record`, the demo, the experiment runner and
//! the DDS benchmark all read it here, so a malformed value is one named error everywhere
//! instead of a silent fall-back to domain 0, where a real robot may be listening.

/// A `ROS_DOMAIN_ID` that is not a domain.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DomainError {
    /// Not a whole number.
    #[error("ROS_DOMAIN_ID={0:?} is not an integer (a DDS domain is 0-232)")]
    NotANumber(String),
    /// Outside the domains ROS 2 allows.
    #[error("ROS_DOMAIN_ID={0} is outside 0-232")]
    OutOfRange(u64),
}

/// The domain `raw` names: `None` when unset or empty (the caller's default), an error when it
/// is not an integer in 0-232 (ROS 2's range; surrounding whitespace is allowed).
pub fn parse_domain(raw: Option<&str>) -> Result<Option<u16>, DomainError> {
    let Some(text) = raw.map(str::trim).filter(|t| !t.is_empty()) else {
        return Ok(None);
    };
    let value: u64 = text
        .parse()
        .map_err(|_| DomainError::NotANumber(text.to_string()))?;
    if value > 232 {
        return Err(DomainError::OutOfRange(value));
    }
    Ok(Some(value as u16))
}

/// `ROS_DOMAIN_ID` from the environment (see [`parse_domain`]).
pub fn domain_from_env() -> Result<Option<u16>, DomainError> {
    parse_domain(std::env::var("ROS_DOMAIN_ID").ok().as_deref())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_is_an_integer_from_0_to_232_and_anything_else_is_named() {
        assert_eq!(parse_domain(None), Ok(None));
        assert_eq!(parse_domain(Some("  ")), Ok(None));
        assert_eq!(parse_domain(Some("0")), Ok(Some(0)));
        assert_eq!(parse_domain(Some(" 42\n")), Ok(Some(42)));
        assert_eq!(parse_domain(Some("232")), Ok(Some(232)));
        assert_eq!(parse_domain(Some("233")), Err(DomainError::OutOfRange(233)));
        assert_eq!(
            parse_domain(Some("99999999999999999999")),
            Err(DomainError::NotANumber("99999999999999999999".into()))
        );
        for bad in ["-1", "abc", "4.2", "0x10"] {
            let err = parse_domain(Some(bad)).unwrap_err();
            assert!(err.to_string().contains(bad), "{err}");
        }
    }
}
