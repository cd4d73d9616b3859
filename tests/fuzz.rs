//! Random and mutated bytes into every decoder that reads outside input: the CDR mirrors (what
//! the node and the bag reader decode), a rosbag2 bag (its MCAP file and its metadata.yaml) and
//! the config loader. Each must give a value or a named error, never panic, and never allocate
//! what a forged length asks for.

use apc_rl::bag::writer::BagWriter;
use apc_rl::bag::{Bag, cdr};
use apc_rl::config::Config;
use apc_rl::msgs::*;
use proptest::prelude::*;
use serde::de::DeserializeOwned;

/// Decodes `bytes` as every mirrored message the node or a bag reads; `Ok` or `Err`, no panic.
fn decode_all(bytes: &[u8]) {
    fn one<T: DeserializeOwned>(bytes: &[u8]) {
        let _ = cdr::decode::<T>(bytes);
    }
    one::<Odometry>(bytes);
    one::<JointState>(bytes);
    one::<Twist>(bytes);
    one::<TwistStamped>(bytes);
    one::<Path>(bytes);
    one::<Float64MultiArray>(bytes);
    one::<StepFeedback>(bytes);
    one::<ActorSelection>(bytes);
    one::<TrainingStatus>(bytes);
    one::<Bool>(bytes);
    one::<Clock>(bytes);
    one::<DiagnosticArray>(bytes);
}

fn joint_state() -> JointState {
    JointState {
        header: Header {
            stamp: Time {
                sec: 12,
                nanosec: 34,
            },
            frame_id: "base_link".into(),
        },
        name: vec!["j1".into(), "j2".into(), "j3".into()],
        position: vec![0.1, 0.2, 0.3],
        velocity: vec![1.0, 2.0, 3.0],
        effort: vec![],
    }
}

/// Valid encodings of a few messages, to be mutated.
fn seeds() -> Vec<Vec<u8>> {
    let path = Path {
        header: Header::default(),
        poses: vec![PoseStamped::default(); 3],
    };
    vec![
        cdr::encode(&joint_state()).unwrap(),
        cdr::encode(&Odometry::default()).unwrap(),
        cdr::encode(&path).unwrap(),
        cdr::encode(&TwistStamped::default()).unwrap(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn random_bytes_never_panic_a_cdr_decoder(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        decode_all(&bytes);
        // with a valid little-endian header in front, the body is parsed in earnest
        let mut framed = vec![0u8, 1, 0, 0];
        framed.extend(&bytes);
        decode_all(&framed);
    }

    #[test]
    fn mutated_messages_never_panic_a_cdr_decoder(
        seed in 0usize..4,
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in any::<prop::sample::Index>(),
    ) {
        let mut bytes = seeds()[seed].clone();
        for (at, value) in &flips {
            let i = at.index(bytes.len());
            bytes[i] = *value;
        }
        decode_all(&bytes);
        decode_all(&bytes[..cut.index(bytes.len() + 1)]);
    }

    #[test]
    fn a_forged_length_is_an_error_not_an_allocation(
        at in prop::sample::select(vec![12usize, 28, 32]),
        len in 0x1000_0000u32..=u32::MAX,
    ) {
        // A JointState's frame_id length (byte 12), name count (28) or first name's length
        // (32) overwritten by a huge count that points far past the end.
        let mut bytes = cdr::encode(&joint_state()).unwrap();
        prop_assert_eq!(&bytes[28..32], &3u32.to_le_bytes(), "the layout this test assumes");
        bytes[at..at + 4].copy_from_slice(&len.to_le_bytes());
        prop_assert!(cdr::decode::<JointState>(&bytes).is_err());
    }
}

/// A small valid MCAP bag: 20 JointState messages.
fn bag(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("bag");
    let mut w = BagWriter::create(&path).unwrap();
    w.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
        .unwrap();
    for k in 0..20 {
        w.write(
            "/joint_states",
            1_000 + k,
            &cdr::encode(&joint_state()).unwrap(),
        )
        .unwrap();
    }
    w.finish().unwrap()
}

/// Opens and reads a bag, decoding every message; every failure must be a named error.
fn read_whole(dir: &std::path::Path) -> Result<usize, String> {
    let bag = Bag::open(dir).map_err(|e| e.to_string())?;
    let out = bag.read(&[]).map_err(|e| e.to_string())?;
    for m in &out.messages {
        let _ = cdr::decode::<JointState>(&m.data);
    }
    Ok(out.messages.len())
}

fn the_file(dir: &std::path::Path, ext: &str) -> std::path::PathBuf {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == ext))
        .unwrap()
}

#[test]
fn the_unmutated_bag_reads_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = bag(tmp.path());
    assert_eq!(read_whole(&dir), Ok(20));
}

proptest! {
    // 300 cases: before the reader had a record length limit, about one mutation in 400 made
    // mcap allocate exabytes and abort the process.
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn a_mutated_mcap_file_is_read_or_refused_by_name(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..12),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let tmp = tempfile::tempdir().unwrap();
        let dir = bag(tmp.path());
        let file = the_file(&dir, "mcap");
        let mut bytes = std::fs::read(&file).unwrap();
        for (at, value) in &flips {
            let i = at.index(bytes.len());
            bytes[i] = *value;
        }
        if let Some(cut) = cut {
            bytes.truncate(cut.index(bytes.len()));
        }
        std::fs::write(&file, &bytes).unwrap();
        if let Err(e) = read_whole(&dir) {
            prop_assert!(!e.is_empty());
            prop_assert!(e.contains("bag"), "the error names the bag or its file: {}", e);
        }
    }

    #[test]
    fn a_mutated_metadata_file_is_read_or_refused_by_name(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let tmp = tempfile::tempdir().unwrap();
        let dir = bag(tmp.path());
        let file = dir.join("metadata.yaml");
        let mut bytes = std::fs::read(&file).unwrap();
        for (at, value) in &flips {
            let i = at.index(bytes.len());
            bytes[i] = *value;
        }
        std::fs::write(&file, &bytes).unwrap();
        if let Err(e) = read_whole(&dir) {
            prop_assert!(e.contains("bag"), "the error names the bag or its file: {}", e);
        }
    }
}

fn shipped_config() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/franka_kitchen.yaml"
    ))
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn a_mutated_config_loads_or_names_its_error(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<char>()), 1..6),
        drop_line in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let text = shipped_config();
        let mut chars: Vec<char> = text.chars().collect();
        for (at, c) in &flips {
            let i = at.index(chars.len());
            chars[i] = *c;
        }
        let mut text: String = chars.into_iter().collect();
        if let Some(line) = drop_line {
            let lines: Vec<&str> = text.lines().collect();
            let k = line.index(lines.len());
            text = lines
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != k)
                .map(|(_, l)| format!("{l}\n"))
                .collect();
        }
        if let Err(e) = Config::from_yaml(&text, "fuzz.yaml") {
            prop_assert!(e.to_string().starts_with("fuzz.yaml"), "{}", e);
        }
    }

    #[test]
    fn random_text_never_panics_the_config_loader(text in "\\PC{0,400}") {
        if let Err(e) = Config::from_yaml(&text, "fuzz.yaml") {
            prop_assert!(e.to_string().starts_with("fuzz.yaml"), "{}", e);
        }
    }
}
