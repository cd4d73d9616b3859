//! Writing rosbag2 directories: one MCAP file (ros2 profile, `ros2msg` schemas generated from
//! the mirrors, CDR messages, zstd chunks) and a version-8 metadata.yaml.
//!
//! Crash safety: MCAP is append-only. [`BagWriter::flush`] closes the current chunk and rewrites
//! metadata.yaml atomically, so a writer killed at any point leaves a bag whose messages up to
//! the last flush are readable (by this crate, and by `rosbags`, which reads MCAP linearly);
//! [`BagWriter::finish`] adds the summary section and the final counts.

use super::BagError;
use super::metadata::{Metadata, TopicInfo};
use crate::checkpoint::write_atomically;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// An open bag being written.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<String, (u16, usize)>,
    topics: Vec<TopicInfo>,
    start: Option<i64>,
    end: i64,
    count: u64,
    sequence: u32,
    distro: String,
    custom_data: BTreeMap<String, String>,
}

impl BagWriter {
    /// Creates `dir` (which must not exist yet) with an empty bag in it.
    pub fn create(dir: impl AsRef<Path>) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        let io = |source| BagError::Io {
            path: dir.clone(),
            source,
        };
        if dir.exists() {
            return Err(BagError::Storage {
                path: dir,
                reason: "already exists; a bag is written into a new directory".into(),
            });
        }
        std::fs::create_dir_all(&dir).map_err(io)?;
        let stem = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let file_name = format!("{stem}_0.mcap");
        let file = File::create(dir.join(&file_name)).map_err(io)?;
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library("apc_rl")
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(1 << 20))
            .create(BufWriter::new(file))
            .map_err(|e| BagError::Storage {
                path: dir.join(&file_name),
                reason: e.to_string(),
            })?;
        let mut w = Self {
            dir,
            file_name,
            mcap: Some(mcap),
            channels: HashMap::new(),
            topics: Vec::new(),
            start: None,
            end: 0,
            count: 0,
            sequence: 0,
            distro: "jazzy".into(),
            custom_data: BTreeMap::new(),
        };
        w.write_metadata()?;
        Ok(w)
    }

    /// An entry of metadata.yaml's `custom_data`.
    pub fn set_custom_data(&mut self, key: &str, value: &str) {
        self.custom_data.insert(key.into(), value.into());
    }

    /// Declares a topic of `ros_type` (`pkg/msg/Type`) with its offered QoS string.
    pub fn add_topic(
        &mut self,
        name: &str,
        ros_type: &str,
        offered_qos: &str,
    ) -> Result<(), BagError> {
        if self.channels.contains_key(name) {
            return Ok(());
        }
        let schema =
            crate::msgs::schema::definition(ros_type).ok_or_else(|| BagError::UnknownType {
                bag: self.dir.clone(),
                topic: name.into(),
                ros_type: ros_type.into(),
            })?;
        let storage = self.storage_error();
        let mcap = self
            .mcap
            .as_mut()
            .ok_or_else(|| storage("already finished".into()))?;
        let schema_id = mcap
            .add_schema(ros_type, "ros2msg", schema.as_bytes())
            .map_err(|e| storage(e.to_string()))?;
        let metadata =
            BTreeMap::from([("offered_qos_profiles".to_string(), offered_qos.to_string())]);
        let id = mcap
            .add_channel(schema_id, name, "cdr", &metadata)
            .map_err(|e| storage(e.to_string()))?;
        self.channels.insert(name.into(), (id, self.topics.len()));
        self.topics.push(TopicInfo {
            name: name.into(),
            ros_type: ros_type.into(),
            serialization_format: "cdr".into(),
            count: 0,
            offered_qos: offered_qos.into(),
        });
        Ok(())
    }

    fn storage_error(&self) -> impl Fn(String) -> BagError + use<> {
        let path = self.dir.join(&self.file_name);
        move |reason| BagError::Storage {
            path: path.clone(),
            reason,
        }
    }

    /// Appends one CDR message (with its encapsulation header) on a declared topic.
    pub fn write(&mut self, topic: &str, log_time: i64, data: &[u8]) -> Result<(), BagError> {
        let storage = self.storage_error();
        let &(id, index) = self
            .channels
            .get(topic)
            .ok_or_else(|| storage(format!("topic {topic} was not declared")))?;
        let mcap = self
            .mcap
            .as_mut()
            .ok_or_else(|| storage("already finished".into()))?;
        mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: self.sequence,
                log_time: log_time.max(0) as u64,
                publish_time: log_time.max(0) as u64,
            },
            data,
        )
        .map_err(|e| storage(e.to_string()))?;
        self.sequence = self.sequence.wrapping_add(1);
        self.topics[index].count += 1;
        self.count += 1;
        self.start = Some(self.start.map_or(log_time, |s| s.min(log_time)));
        self.end = self.end.max(log_time);
        Ok(())
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.count
    }

    /// Closes the current chunk and rewrites metadata.yaml: everything written so far survives
    /// a crash.
    pub fn flush(&mut self) -> Result<(), BagError> {
        let storage = self.storage_error();
        if let Some(m) = self.mcap.as_mut() {
            m.flush().map_err(|e| storage(e.to_string()))?;
        }
        self.write_metadata()
    }

    /// Writes the summary section and the final metadata.yaml.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let storage = self.storage_error();
        if let Some(mut m) = self.mcap.take() {
            m.finish().map_err(|e| storage(e.to_string()))?;
        }
        self.write_metadata()?;
        Ok(self.dir.clone())
    }

    fn write_metadata(&mut self) -> Result<(), BagError> {
        let start = self.start.unwrap_or(0);
        let meta = Metadata {
            version: 8,
            storage: "mcap".into(),
            start_ns: start,
            duration_ns: (self.end - start).max(0),
            message_count: self.count,
            topics: self.topics.clone(),
            files: vec![self.file_name.clone()],
            ros_distro: Some(self.distro.clone()),
            custom_data: self.custom_data.clone(),
        };
        write_atomically(
            &self.dir.join("metadata.yaml"),
            meta.to_yaml_v8().as_bytes(),
        )
        .map_err(|e| BagError::Storage {
            path: self.dir.join("metadata.yaml"),
            reason: e.to_string(),
        })
    }
}

impl Drop for BagWriter {
    /// A writer dropped without [`BagWriter::finish`] (an error path) still closes its file.
    fn drop(&mut self) {
        if let Some(mut m) = self.mcap.take() {
            let _ = m.finish();
            let _ = self.write_metadata();
        }
    }
}
