//! CDR payloads as rosbag2 stores them: a 4-byte encapsulation header (`00 01 00 00` little
//! endian, `00 00 00 00` big endian) and the body, decoded with cdr-encoding (what RustDDS uses).

use byteorder::{BigEndian, LittleEndian};
use serde::Serialize;
use serde::de::DeserializeOwned;

/// Decodes one message; the error says what was wrong with the bytes.
pub fn decode<T: DeserializeOwned>(data: &[u8]) -> Result<T, String> {
    if data.len() < 4 {
        return Err(format!(
            "{} bytes: shorter than the 4-byte CDR header",
            data.len()
        ));
    }
    let body = &data[4..];
    let decoded = match (data[0], data[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(body),
        (a, b) => return Err(format!("unknown CDR encapsulation {a:02x} {b:02x}")),
    };
    decoded.map(|(v, _)| v).map_err(|e| e.to_string())
}

/// Encodes one message as little-endian CDR with its header.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    out.extend_from_slice(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Time, Twist, TwistStamped};

    #[test]
    fn round_trips_and_reads_big_endian() {
        let mut m = TwistStamped {
            header: Header {
                stamp: Time::from_nanos(1_500_000_123),
                frame_id: "base".into(),
            },
            twist: Twist::default(),
        };
        m.twist.linear.x = 0.25;
        let bytes = encode(&m).unwrap();
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(decode::<TwistStamped>(&bytes).unwrap(), m);
        let mut be = vec![0, 0, 0, 0];
        be.extend(cdr_encoding::to_vec::<TwistStamped, BigEndian>(&m).unwrap());
        assert_eq!(decode::<TwistStamped>(&be).unwrap(), m);
        assert!(
            decode::<TwistStamped>(&bytes[..3])
                .unwrap_err()
                .contains("shorter")
        );
        assert!(
            decode::<TwistStamped>(&[7, 7, 0, 0])
                .unwrap_err()
                .contains("encapsulation")
        );
        assert!(decode::<TwistStamped>(&bytes[..20]).is_err());
    }
}
