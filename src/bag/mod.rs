//! rosbag2 bags: read (MCAP and sqlite3 storage, metadata versions 1-9) and write (MCAP, ros2
//! profile, `ros2msg` schemas, CDR, metadata version 8), without ROS or DDS.
//!
//! Reading goes through the `mcap` crate and rusqlite; messages come back as raw CDR with their
//! topic, type and log time, and [`cdr::decode`] turns them into the [`crate::msgs`] mirrors.
//! A storage file that ends early (a killed recorder) yields every message before the damage
//! and counts the rest as bad; so does an undecodable message.
//!
//! The metadata.yaml handling is hand-written (in [`metadata`]) because no Rust crate writes
//! rosbag2 metadata, and rosbags-rs reads but does not write.

pub mod cdr;
pub mod dataset;
pub mod metadata;
pub mod writer;

pub use metadata::{Metadata, TopicInfo};

use std::path::{Path, PathBuf};

/// Why a bag could not be read.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The directory has no metadata.yaml.
    #[error(
        "{path}: no metadata.yaml (not a rosbag2 directory; `ros2 bag reindex` can rebuild it)"
    )]
    MissingMetadata {
        /// The directory.
        path: PathBuf,
    },
    /// metadata.yaml is malformed.
    #[error("{path}: {reason}")]
    Metadata {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A storage file is missing or unreadable from its start.
    #[error("{path}: {reason}")]
    Storage {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A topic asked for is not in the bag.
    #[error("{bag}: topic {topic} is not in the bag (it has {available})")]
    TopicNotInBag {
        /// The bag.
        bag: PathBuf,
        /// The topic.
        topic: String,
        /// The topics it has.
        available: String,
    },
    /// A topic's type has no mirror.
    #[error("{bag}: topic {topic} has type {ros_type}, which apc_rl cannot decode")]
    UnknownType {
        /// The bag.
        bag: PathBuf,
        /// The topic.
        topic: String,
        /// Its type.
        ros_type: String,
    },
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// One stored message, still serialised.
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    /// Topic.
    pub topic: String,
    /// `pkg/msg/Type`.
    pub ros_type: String,
    /// Receive (log) time, nanoseconds since the epoch.
    pub log_time: i64,
    /// CDR bytes with the encapsulation header.
    pub data: Vec<u8>,
}

/// Messages read from a bag, and what could not be read.
#[derive(Debug, Default)]
pub struct ReadOutcome {
    /// Good messages in log-time order.
    pub messages: Vec<RawMessage>,
    /// One line per problem (a truncated file, a bad record).
    pub problems: Vec<String>,
}

/// An open rosbag2 directory.
#[derive(Debug, Clone)]
pub struct Bag {
    /// Its directory.
    pub dir: PathBuf,
    /// Its metadata.
    pub metadata: Metadata,
}

impl Bag {
    /// Opens the bag in `dir` (reads metadata.yaml).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        let path = dir.join("metadata.yaml");
        if !path.exists() {
            return Err(BagError::MissingMetadata { path: dir });
        }
        let text = std::fs::read_to_string(&path).map_err(|source| BagError::Io {
            path: path.clone(),
            source,
        })?;
        let metadata = Metadata::parse(&text).map_err(|reason| BagError::Metadata {
            path: path.clone(),
            reason,
        })?;
        if !matches!(metadata.storage.as_str(), "mcap" | "sqlite3") {
            return Err(BagError::Metadata {
                path,
                reason: format!(
                    "storage `{}` is not supported (mcap or sqlite3)",
                    metadata.storage
                ),
            });
        }
        Ok(Self { dir, metadata })
    }

    /// The topic named `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.metadata.topics.iter().find(|t| t.name == name)
    }

    /// Checks that every topic in `names` is in the bag.
    pub fn require(&self, names: &[&str]) -> Result<(), BagError> {
        for name in names {
            if self.topic(name).is_none() {
                return Err(BagError::TopicNotInBag {
                    bag: self.dir.clone(),
                    topic: name.to_string(),
                    available: self
                        .metadata
                        .topics
                        .iter()
                        .map(|t| t.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
        }
        Ok(())
    }

    /// Reads every message of `topics` (all topics when empty), in log-time order.
    pub fn read(&self, topics: &[&str]) -> Result<ReadOutcome, BagError> {
        self.require(topics)?;
        let wanted = |t: &str| topics.is_empty() || topics.contains(&t);
        let mut out = ReadOutcome::default();
        for file in &self.metadata.files {
            let path = self.dir.join(file);
            match self.metadata.storage.as_str() {
                "mcap" => read_mcap(&path, &wanted, &mut out)?,
                _ => read_sqlite(&path, &wanted, &mut out)?,
            }
        }
        out.messages.sort_by_key(|m| m.log_time);
        Ok(out)
    }
}

fn read_mcap(
    path: &Path,
    wanted: &dyn Fn(&str) -> bool,
    out: &mut ReadOutcome,
) -> Result<(), BagError> {
    let bytes = std::fs::read(path).map_err(|source| BagError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(BagError::Storage {
            path: path.to_path_buf(),
            reason: format!(
                "not an MCAP file ({} bytes, no MCAP magic at the start)",
                bytes.len()
            ),
        });
    }
    // The sans-io reader with a record length limit: mcap's MessageStream has none inside
    // chunks, so a corrupt length there made it allocate whatever the length said (found by
    // tests/fuzz.rs). A record or decompressed chunk may be larger than the file, but not by
    // more than any compressor achieves on CDR.
    let limit = bytes.len().saturating_mul(64).max(64 << 20);
    let mut reader = mcap::sans_io::MessageReader::new_with_options(
        mcap::sans_io::LinearReaderOptions::default()
            .with_record_length_limit(limit)
            .with_skip_end_magic(true),
    );
    let mut rest: &[u8] = &bytes;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(mcap::sans_io::MessageReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            Ok(mcap::sans_io::MessageReadEvent::Message(m)) => {
                if !wanted(&m.channel.topic) {
                    continue;
                }
                out.messages.push(RawMessage {
                    topic: m.channel.topic.clone(),
                    ros_type: m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    log_time: m.log_time as i64,
                    data: m.data.into_owned(),
                });
            }
            Err(e) => {
                out.problems.push(format!(
                    "{}: reading stopped after {} messages: {e}",
                    path.display(),
                    out.messages.len()
                ));
                break;
            }
        }
    }
    Ok(())
}

fn read_sqlite(
    path: &Path,
    wanted: &dyn Fn(&str) -> bool,
    out: &mut ReadOutcome,
) -> Result<(), BagError> {
    let err = |e: rusqlite::Error| BagError::Storage {
        path: path.to_path_buf(),
        reason: format!("sqlite3: {e}"),
    };
    if !path.exists() {
        return Err(BagError::Storage {
            path: path.to_path_buf(),
            reason: "storage file missing".into(),
        });
    }
    let db =
        rusqlite::Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .map_err(err)?;
    let mut stmt = db
        .prepare(
            "SELECT topics.name, topics.type, messages.timestamp, messages.data \
             FROM messages JOIN topics ON messages.topic_id = topics.id ORDER BY messages.timestamp",
        )
        .map_err(err)?;
    let rows = stmt
        .query_map([], |r| {
            Ok(RawMessage {
                topic: r.get(0)?,
                ros_type: r.get(1)?,
                log_time: r.get(2)?,
                data: r.get(3)?,
            })
        })
        .map_err(err)?;
    for row in rows {
        match row {
            Ok(m) if wanted(&m.topic) => out.messages.push(m),
            Ok(_) => {}
            Err(e) => out
                .problems
                .push(format!("{}: bad row: {e}", path.display())),
        }
    }
    Ok(())
}
