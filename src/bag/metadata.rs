//! rosbag2's `metadata.yaml`: read for versions 1 to 9, written as version 8, the newest that
//! Humble, Iron, Jazzy and the `rosbags` library all read (9 changes the QoS field to a YAML
//! list, which Humble and Iron cannot parse). Version 8 requires `ros_distro`; every topic
//! carries its offered QoS as a YAML string with integer enums, and a `type_description_hash`.

use serde_yaml::Value;
use std::collections::BTreeMap;

/// One topic as the metadata lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub ros_type: String,
    /// `cdr`.
    pub serialization_format: String,
    /// Messages on it.
    pub count: u64,
    /// The offered QoS, as stored.
    pub offered_qos: String,
}

/// What metadata.yaml says of a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct Metadata {
    /// Format version.
    pub version: u64,
    /// `mcap` or `sqlite3`.
    pub storage: String,
    /// First message time, nanoseconds since the epoch.
    pub start_ns: i64,
    /// Span of the messages, nanoseconds.
    pub duration_ns: i64,
    /// Total messages.
    pub message_count: u64,
    /// Topics.
    pub topics: Vec<TopicInfo>,
    /// Storage files, relative to the bag directory.
    pub files: Vec<String>,
    /// The writer's ROS distribution (version >= 8).
    pub ros_distro: Option<String>,
    /// `custom_data` entries.
    pub custom_data: BTreeMap<String, String>,
}

fn get<'a>(v: &'a Value, key: &str) -> Option<&'a Value> {
    v.get(key)
}

fn int(v: Option<&Value>) -> Option<i64> {
    v.and_then(|x| x.as_i64().or_else(|| x.as_u64().map(|u| u as i64)))
}

impl Metadata {
    /// Parses metadata.yaml text; the error names the missing or malformed field.
    pub fn parse(text: &str) -> Result<Self, String> {
        let root: Value = serde_yaml::from_str(text).map_err(|e| e.to_string())?;
        let info = get(&root, "rosbag2_bagfile_information")
            .ok_or("no `rosbag2_bagfile_information` section")?;
        let version = int(get(info, "version")).ok_or("no `version`")? as u64;
        if !(1..=9).contains(&version) {
            return Err(format!("version {version} is not one of 1-9"));
        }
        let storage = get(info, "storage_identifier")
            .and_then(Value::as_str)
            .ok_or("no `storage_identifier`")?
            .to_string();
        let start_ns =
            int(get(info, "starting_time").and_then(|s| s.get("nanoseconds_since_epoch")))
                .unwrap_or(0);
        let duration_ns =
            int(get(info, "duration").and_then(|s| s.get("nanoseconds"))).unwrap_or(0);
        let message_count = int(get(info, "message_count")).unwrap_or(0) as u64;
        let mut topics = Vec::new();
        for (i, t) in get(info, "topics_with_message_count")
            .and_then(Value::as_sequence)
            .map(|s| s.as_slice())
            .unwrap_or(&[])
            .iter()
            .enumerate()
        {
            let m = t
                .get("topic_metadata")
                .ok_or_else(|| format!("topics_with_message_count[{i}]: no `topic_metadata`"))?;
            let field = |k: &str| -> Result<String, String> {
                m.get(k)
                    .and_then(Value::as_str)
                    .map(str::to_string)
                    .ok_or_else(|| {
                        format!("topics_with_message_count[{i}].topic_metadata: no `{k}`")
                    })
            };
            let offered_qos = match m.get("offered_qos_profiles") {
                Some(Value::String(s)) => s.clone(),
                Some(other) => serde_yaml::to_string(other).unwrap_or_default(),
                None => String::new(),
            };
            topics.push(TopicInfo {
                name: field("name")?,
                ros_type: field("type")?,
                serialization_format: field("serialization_format")?,
                count: int(t.get("message_count")).unwrap_or(0) as u64,
                offered_qos,
            });
        }
        let mut files: Vec<String> = get(info, "relative_file_paths")
            .and_then(Value::as_sequence)
            .map(|s| {
                s.iter()
                    .filter_map(|f| f.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default();
        if files.is_empty()
            && let Some(fs) = get(info, "files").and_then(Value::as_sequence)
        {
            files = fs
                .iter()
                .filter_map(|f| f.get("path").and_then(Value::as_str).map(str::to_string))
                .collect();
        }
        let custom_data = get(info, "custom_data")
            .and_then(Value::as_mapping)
            .map(|m| {
                m.iter()
                    .filter_map(|(k, v)| Some((k.as_str()?.to_string(), v.as_str()?.to_string())))
                    .collect()
            })
            .unwrap_or_default();
        Ok(Self {
            version,
            storage,
            start_ns,
            duration_ns,
            message_count,
            topics,
            files,
            ros_distro: get(info, "ros_distro")
                .and_then(Value::as_str)
                .map(str::to_string),
            custom_data,
        })
    }

    /// Version-8 metadata.yaml text.
    pub fn to_yaml_v8(&self) -> String {
        use serde_yaml::{Mapping, Value as V};
        let mut m = Mapping::new();
        let ns = |k: &str, n: i64| {
            let mut x = Mapping::new();
            x.insert(V::from(k), V::from(n));
            V::Mapping(x)
        };
        m.insert("version".into(), V::from(8));
        m.insert("storage_identifier".into(), V::from(self.storage.clone()));
        m.insert("duration".into(), ns("nanoseconds", self.duration_ns));
        m.insert(
            "starting_time".into(),
            ns("nanoseconds_since_epoch", self.start_ns),
        );
        m.insert("message_count".into(), V::from(self.message_count));
        let topics: Vec<V> = self
            .topics
            .iter()
            .map(|t| {
                let mut tm = Mapping::new();
                tm.insert("name".into(), V::from(t.name.clone()));
                tm.insert("type".into(), V::from(t.ros_type.clone()));
                tm.insert(
                    "serialization_format".into(),
                    V::from(t.serialization_format.clone()),
                );
                tm.insert(
                    "offered_qos_profiles".into(),
                    V::from(t.offered_qos.clone()),
                );
                tm.insert("type_description_hash".into(), V::from(""));
                let mut e = Mapping::new();
                e.insert("topic_metadata".into(), V::Mapping(tm));
                e.insert("message_count".into(), V::from(t.count));
                V::Mapping(e)
            })
            .collect();
        m.insert("topics_with_message_count".into(), V::Sequence(topics));
        m.insert("compression_format".into(), V::from(""));
        m.insert("compression_mode".into(), V::from(""));
        m.insert(
            "relative_file_paths".into(),
            V::Sequence(self.files.iter().map(|f| V::from(f.clone())).collect()),
        );
        let files: Vec<V> = self
            .files
            .iter()
            .map(|f| {
                let mut fm = Mapping::new();
                fm.insert("path".into(), V::from(f.clone()));
                fm.insert(
                    "starting_time".into(),
                    ns("nanoseconds_since_epoch", self.start_ns),
                );
                fm.insert("duration".into(), ns("nanoseconds", self.duration_ns));
                fm.insert("message_count".into(), V::from(self.message_count));
                V::Mapping(fm)
            })
            .collect();
        m.insert("files".into(), V::Sequence(files));
        let custom: Mapping = self
            .custom_data
            .iter()
            .map(|(k, v)| (V::from(k.clone()), V::from(v.clone())))
            .collect();
        m.insert("custom_data".into(), V::Mapping(custom));
        m.insert(
            "ros_distro".into(),
            V::from(self.ros_distro.clone().unwrap_or_else(|| "jazzy".into())),
        );
        let mut root = Mapping::new();
        root.insert("rosbag2_bagfile_information".into(), V::Mapping(m));
        serde_yaml::to_string(&V::Mapping(root)).unwrap_or_default()
    }
}

/// The offered-QoS string of one publisher as rosbag2 version 8 stores it (integer enums:
/// history 1 keep-last, reliability 1 reliable / 2 best-effort, durability 1 transient-local /
/// 2 volatile, liveliness 1 automatic; durations "infinite").
pub fn offered_qos_v8(reliable: bool, transient_local: bool, depth: usize) -> String {
    let inf = "{nsec: 4294967295, sec: 2147483647}";
    format!(
        "- avoid_ros_namespace_conventions: false\n  deadline: {inf}\n  depth: {depth}\n  durability: {}\n  history: 1\n  lifespan: {inf}\n  liveliness: 1\n  liveliness_lease_duration: {inf}\n  reliability: {}",
        if transient_local { 1 } else { 2 },
        if reliable { 1 } else { 2 },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_v8_parses_back() {
        let m = Metadata {
            version: 8,
            storage: "mcap".into(),
            start_ns: 1_700_000_000_000_000_000,
            duration_ns: 5_000,
            message_count: 3,
            topics: vec![TopicInfo {
                name: "/odom".into(),
                ros_type: "nav_msgs/msg/Odometry".into(),
                serialization_format: "cdr".into(),
                count: 3,
                offered_qos: offered_qos_v8(true, false, 10),
            }],
            files: vec!["x_0.mcap".into()],
            ros_distro: Some("jazzy".into()),
            custom_data: BTreeMap::from([("a".to_string(), "b".to_string())]),
        };
        let back = Metadata::parse(&m.to_yaml_v8()).unwrap();
        assert_eq!(back, m);
        assert!(
            Metadata::parse("x: 1")
                .unwrap_err()
                .contains("rosbag2_bagfile_information")
        );
        let v10 = m.to_yaml_v8().replace("version: 8", "version: 10");
        assert!(Metadata::parse(&v10).unwrap_err().contains("version 10"));
    }
}
