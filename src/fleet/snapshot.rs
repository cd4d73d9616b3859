//! A policy snapshot on the wire ([`crate::msgs::PolicySnapshot`]): the learner's weights
//! ([`crate::apc::Policy::learner_params`]) as little-endian f32 or bf16 bytes, cut into
//! chunks of at most `chunk_bytes` (Fast DDS readers lose bursts of samples above about 1 MB,
//! docs/ROS.md "Large samples"), and the robot's [`Assembler`] that puts one version back
//! together from chunks that may come with another version's in between.

pub use crate::config::node::Encoding;
use crate::msgs::{Header, PolicySnapshot};
use crate::nn::amx::{from_bf16, to_bf16};

/// What every chunk of one snapshot says about it.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotInfo {
    /// The learner's id.
    pub learner_id: String,
    /// The agent spec's hash.
    pub spec_hash: String,
    /// Update rounds when taken.
    pub version: u64,
    /// The warm-up is over.
    pub learning: bool,
    /// When it was taken.
    pub header: Header,
}

/// `values` as chunks of at most `chunk_bytes` bytes (whole weights; at least one chunk).
pub fn encode(
    info: &SnapshotInfo,
    values: &[f32],
    encoding: Encoding,
    chunk_bytes: usize,
) -> Vec<PolicySnapshot> {
    let mut bytes = Vec::with_capacity(values.len() * encoding.width());
    match encoding {
        Encoding::F32 => values
            .iter()
            .for_each(|v| bytes.extend_from_slice(&v.to_le_bytes())),
        Encoding::Bf16 => values
            .iter()
            .for_each(|v| bytes.extend_from_slice(&to_bf16(*v).to_le_bytes())),
    }
    let per_chunk = (chunk_bytes / encoding.width()).max(1) * encoding.width();
    let pieces: Vec<&[u8]> = if bytes.is_empty() {
        vec![&[]]
    } else {
        bytes.chunks(per_chunk).collect()
    };
    let chunks = pieces.len() as u32;
    pieces
        .into_iter()
        .enumerate()
        .map(|(i, data)| PolicySnapshot {
            header: info.header.clone(),
            learner_id: info.learner_id.clone(),
            spec_hash: info.spec_hash.clone(),
            version: info.version,
            learning: info.learning,
            chunk: i as u32,
            chunks,
            values: values.len() as u32,
            encoding: encoding.name().to_string(),
            data: data.to_vec(),
        })
        .collect()
}

/// One snapshot being put together.
struct Partial {
    info: SnapshotInfo,
    chunks: u32,
    values: u32,
    encoding: Encoding,
    parts: Vec<Option<Vec<u8>>>,
    have: u32,
}

/// Puts chunks back together into whole snapshots, newest version wins: a chunk of an older
/// version than one already assembled, or than the one being assembled, is dropped.
#[derive(Default)]
pub struct Assembler {
    partial: Option<Partial>,
    /// The newest version assembled.
    done: Option<u64>,
}

impl Assembler {
    /// Takes a chunk; a whole snapshot's info and weights once its last chunk came, `Err` for a
    /// chunk that cannot be part of one (named).
    pub fn offer(
        &mut self,
        chunk: PolicySnapshot,
    ) -> Result<Option<(SnapshotInfo, Vec<f32>)>, String> {
        let encoding = Encoding::parse(&chunk.encoding).ok_or_else(|| {
            format!(
                "snapshot {}: unknown encoding `{}` (f32 or bf16)",
                chunk.version, chunk.encoding
            )
        })?;
        if chunk.chunks == 0 || chunk.chunk >= chunk.chunks {
            return Err(format!(
                "snapshot {}: chunk {} of {}",
                chunk.version, chunk.chunk, chunk.chunks
            ));
        }
        if self.done.is_some_and(|v| chunk.version <= v) {
            return Ok(None);
        }
        let info = SnapshotInfo {
            learner_id: chunk.learner_id,
            spec_hash: chunk.spec_hash,
            version: chunk.version,
            learning: chunk.learning,
            header: chunk.header,
        };
        let fresh = match &self.partial {
            Some(p) if p.info.version > info.version => return Ok(None),
            Some(p) => {
                p.info != info
                    || p.chunks != chunk.chunks
                    || p.values != chunk.values
                    || p.encoding != encoding
            }
            None => true,
        };
        if fresh {
            self.partial = Some(Partial {
                info,
                chunks: chunk.chunks,
                values: chunk.values,
                encoding,
                parts: vec![None; chunk.chunks as usize],
                have: 0,
            });
        }
        let Some(p) = self.partial.as_mut() else {
            return Ok(None);
        };
        let slot = &mut p.parts[chunk.chunk as usize];
        if slot.is_none() {
            *slot = Some(chunk.data);
            p.have += 1;
        }
        if p.have < p.chunks {
            return Ok(None);
        }
        let Some(p) = self.partial.take() else {
            return Ok(None);
        };
        self.done = Some(p.info.version);
        let mut bytes = Vec::with_capacity(p.parts.iter().flatten().map(Vec::len).sum());
        p.parts
            .iter()
            .flatten()
            .for_each(|part| bytes.extend_from_slice(part));
        let w = p.encoding.width();
        if bytes.len() != p.values as usize * w {
            return Err(format!(
                "snapshot {}: {} bytes for {} {} values",
                p.info.version,
                bytes.len(),
                p.values,
                p.encoding.name()
            ));
        }
        let values = match p.encoding {
            Encoding::F32 => bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect(),
            Encoding::Bf16 => bytes
                .chunks_exact(2)
                .map(|b| from_bf16(u16::from_le_bytes([b[0], b[1]])))
                .collect(),
        };
        Ok(Some((p.info, values)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(version: u64) -> SnapshotInfo {
        SnapshotInfo {
            learner_id: "l".into(),
            spec_hash: "h".into(),
            version,
            learning: true,
            header: Header::default(),
        }
    }

    #[test]
    fn chunks_in_any_order_give_the_weights_back_and_bf16_rounds_them() {
        let values: Vec<f32> = (0..1001).map(|i| (i as f32).sin() * 3.0).collect();
        let chunks = encode(&info(3), &values, Encoding::F32, 400);
        assert_eq!(chunks.len(), 11, "100 weights of 4 bytes a chunk");
        assert!(chunks.iter().all(|c| c.data.len() <= 400 && c.chunks == 11));
        let mut a = Assembler::default();
        let mut out = None;
        for c in chunks.into_iter().rev() {
            if let Some(done) = a.offer(c).unwrap() {
                out = Some(done);
            }
        }
        let (got, back) = out.expect("assembled");
        assert_eq!(got.version, 3);
        assert_eq!(back, values);
        let chunks = encode(&info(4), &values, Encoding::Bf16, 400);
        assert_eq!(chunks.len(), 6);
        let mut back = None;
        for c in chunks {
            back = a.offer(c).unwrap().or(back);
        }
        let (_, back) = back.unwrap();
        for (b, v) in back.iter().zip(&values) {
            assert_eq!(*b, from_bf16(to_bf16(*v)));
        }
    }

    #[test]
    fn a_newer_version_replaces_a_partial_one_and_older_chunks_are_dropped() {
        let values = vec![1.0f32; 20];
        let old = encode(&info(1), &values, Encoding::F32, 16);
        let new = encode(&info(2), &values, Encoding::F32, 16);
        let mut a = Assembler::default();
        assert!(a.offer(old[0].clone()).unwrap().is_none());
        // The newer version starts: the older one is given up.
        for c in &new[..4] {
            assert!(a.offer(c.clone()).unwrap().is_none());
        }
        assert!(a.offer(old[1].clone()).unwrap().is_none(), "older: dropped");
        let done = a.offer(new[4].clone()).unwrap().unwrap();
        assert_eq!(done.0.version, 2);
        // Once 2 is whole, 1 never completes, nor does 2 again.
        for c in old.iter().chain(&new) {
            assert!(a.offer(c.clone()).unwrap().is_none());
        }
        // Bad chunks are named.
        let mut bad = encode(&info(5), &values, Encoding::F32, 16)[0].clone();
        bad.encoding = "f16".into();
        assert!(a.offer(bad.clone()).unwrap_err().contains("encoding `f16`"));
        bad.encoding = "f32".into();
        bad.chunk = 9;
        assert!(a.offer(bad.clone()).unwrap_err().contains("chunk 9 of 5"));
        let mut short = encode(&info(6), &values, Encoding::F32, 1000);
        short[0].data.truncate(10);
        assert!(
            a.offer(short.remove(0))
                .unwrap_err()
                .contains("10 bytes for 20")
        );
    }
}
