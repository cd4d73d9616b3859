//! `apc bench fleet`: a policy snapshot from a learner to a robot over DDS, sent as `apc learn`
//! sends it (`fleet::snapshot::encode`, chunks on `node.remote.topics.snapshot` through a
//! writer that never waits) and put together as `apc run --learner remote` does (the robot's
//! [`assemble`] on a thread of its own, the policy built from the chunks). Two DDS participants
//! in this process, over loopback. Prints, per encoding, the snapshot's bytes and chunks and
//! the time from its stamp to the robot holding the policy (median, p99, max) beside the
//! 100 ms reference, the snapshots that never arrived, and the same work without DDS (encode,
//! put together, build the policy in this thread): the floor the wire adds to.

use super::Common;
use anyhow::{Result, bail};
use apc_rl::fleet::snapshot::{Assembler, Encoding, SnapshotInfo, encode};
use apc_rl::msgs::{Header, PolicySnapshot};
use apc_rl::ros::fleet::robot::{Taken, assemble};
use apc_rl::ros::io;
use apc_rl::ros::latency::Latency;
use std::time::{Duration, Instant};

/// The time a robot should hold a learner's snapshot by (docs/FLEET.md).
const REFERENCE_MS: f64 = 100.0;

/// Options of `apc bench fleet`.
#[derive(clap::Args)]
pub struct Fleet {
    #[command(flatten)]
    common: Common,
    /// Actors: the prior-free one and the priors (random flows); the kitchen's two priors: 3.
    #[arg(long, default_value_t = 3)]
    actors: usize,
    /// Timed snapshots per encoding (after one untimed, which waits for discovery).
    #[arg(long, default_value_t = 40)]
    snapshots: u64,
    /// Milliseconds from one snapshot to the next; the config's `node.remote.snapshot_period_ms`
    /// by default.
    #[arg(long)]
    period_ms: Option<u64>,
    /// Encodings, in turn (`f32`, `bf16`).
    #[arg(long, value_delimiter = ',', default_value = "f32,bf16")]
    encoding: Vec<String>,
    /// Chunk size in KiB; the config's `node.remote.chunk_kib` by default.
    #[arg(long)]
    chunk_kib: Option<usize>,
    /// The DDS domain of both participants (default: ROS_DOMAIN_ID or 0).
    #[arg(long)]
    domain: Option<u16>,
}

pub fn run(o: Fleet) -> Result<()> {
    let (config, device) = o.common.load()?;
    let domain = match o.domain {
        Some(d) => d,
        None => apc_rl::ros::domain::domain_from_env()?.unwrap_or(0),
    };
    let r = &config.node.remote;
    let period = Duration::from_millis(o.period_ms.unwrap_or(r.snapshot_period_ms));
    let chunk_bytes = o.chunk_kib.unwrap_or(r.chunk_kib) << 10;
    let encodings = o
        .encoding
        .iter()
        .map(|e| match e.as_str() {
            "f32" => Ok(Encoding::F32),
            "bf16" => Ok(Encoding::Bf16),
            other => bail!("--encoding {other}: f32 or bf16"),
        })
        .collect::<Result<Vec<_>>>()?;
    // The learner's networks and the robot's agent of the same spec (the same random flows).
    let agent = |what| {
        super::figures::agent(&config, o.common.obs, o.common.act, o.actors, 0, &device)
            .map_err(|e| anyhow::anyhow!("{what}: {e}"))
    };
    let values = agent("the learner's agent")?.policy().learner_params();
    let base = agent("the robot's agent")?.policy();
    let floor_base = base.clone();
    let (learner_id, spec_hash) = (r.learner_id.clone(), "bench".to_string());

    let rt = crate::runtime()?;
    let _guard = rt.enter();
    let (_lc, mut learner) = io::start_node(domain, "apc_bench_learner", None)?;
    let (_rc, mut robot) = io::start_node(domain, "apc_bench_robot", None)?;
    let writer = io::publisher_never_waiting::<PolicySnapshot>(&mut learner, &r.topics.snapshot)?;
    let chunks = io::subscription::<PolicySnapshot>(&mut robot, &r.topics.snapshot)?;
    let (tx, rx) = std::sync::mpsc::channel();
    {
        let (id, hash) = (learner_id.clone(), spec_hash.clone());
        std::thread::spawn(move || assemble(chunks, base, id, hash, tx));
    }
    println!(
        "{} actors, obs {}, act {}, {} weights; a snapshot every {} ms, chunks of {} KiB, on {}",
        o.actors,
        o.common.obs,
        o.common.act,
        values.len(),
        period.as_millis(),
        chunk_bytes >> 10,
        r.topics.snapshot.name
    );
    let mut version = 0u64;
    // One snapshot: stamped now, encoded, its chunks handed to the writer (those it could not
    // take counted in `unsent`); its bytes and chunks.
    let send = |version: u64, encoding: Encoding, unsent: &mut u64| {
        let info = SnapshotInfo {
            learner_id: learner_id.clone(),
            spec_hash: spec_hash.clone(),
            version,
            learning: true,
            header: io::wall_header(),
        };
        let out = encode(&info, &values, encoding, chunk_bytes);
        let sizes = (out.iter().map(|c| c.data.len()).sum::<usize>(), out.len());
        for c in out {
            if writer.publish(c).is_err() {
                *unsent += 1;
            }
        }
        sizes
    };
    // The robot holding `version` within `wait`: its stamp; snapshots of other versions are
    // passed over, a refused one is an error.
    let held = |version: u64, wait: Duration| -> Result<Option<i64>> {
        let started = Instant::now();
        loop {
            match rx.recv_timeout(wait.saturating_sub(started.elapsed())) {
                Ok(Taken::Policy {
                    version: v,
                    stamp_ns,
                    ..
                }) if v == version => return Ok(Some(stamp_ns)),
                Ok(Taken::Refused { message, .. }) if !message.is_empty() => {
                    bail!("the robot refused a snapshot: {message}")
                }
                Ok(_) => {}
                Err(_) => return Ok(None),
            }
        }
    };
    // Untimed: snapshots once a second until one arrives (samples written before the writer
    // has matched the reader are not delivered).
    let mut matched = false;
    for _ in 0..30 {
        version += 1;
        send(version, Encoding::F32, &mut 0);
        if held(version, Duration::from_secs(1))?.is_some() {
            matched = true;
            break;
        }
    }
    if !matched {
        bail!("no snapshot reached the robot within 30 s (DDS discovery on domain {domain})");
    }
    for encoding in encodings {
        let mut delay = Latency::default();
        let (mut lost, mut unsent, mut bytes, mut pieces) = (0u64, 0u64, 0usize, 0usize);
        for _ in 0..o.snapshots {
            version += 1;
            let started = Instant::now();
            (bytes, pieces) = send(version, encoding, &mut unsent);
            match held(version, 5 * period)? {
                None => lost += 1,
                Some(stamp_ns) => {
                    let ns = (io::wall_clock_ns() - stamp_ns).max(0) as u64;
                    delay.record(Duration::from_nanos(ns));
                }
            }
            std::thread::sleep(period.saturating_sub(started.elapsed()));
        }
        // The same snapshot without DDS: encoded, put together, made a policy, here.
        let mut floor = Latency::default();
        for _ in 0..o.snapshots.clamp(1, 10) {
            version += 1;
            let started = Instant::now();
            let info = SnapshotInfo {
                learner_id: learner_id.clone(),
                spec_hash: spec_hash.clone(),
                version,
                learning: true,
                header: Header::default(),
            };
            let mut assembler = Assembler::default();
            let mut whole = None;
            for c in encode(&info, &values, encoding, chunk_bytes) {
                whole = assembler.offer(c).map_err(anyhow::Error::msg)?.or(whole);
            }
            let Some((info, got)) = whole else {
                bail!("the snapshot's chunks did not make a whole one")
            };
            floor_base
                .with_learner_params(&got, info.learning, info.version)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            floor.record(started.elapsed());
        }
        let floor = floor
            .report()
            .map_or("-".into(), |f| format!("{:.1} ms", f.p50_us as f64 / 1e3));
        let line = match delay.report() {
            Some(d) => format!(
                "median {:.1} ms, p99 {:.1} ms, max {:.1} ms (reference {REFERENCE_MS:.0} ms; median {:.2}x it)",
                d.p50_us as f64 / 1e3,
                d.p99_us as f64 / 1e3,
                d.max_us as f64 / 1e3,
                d.p50_us as f64 / 1e3 / REFERENCE_MS
            ),
            None => "none held".into(),
        };
        println!(
            "snapshot {}: {bytes} bytes in {pieces} chunks; stamp -> robot holds it: {line}; {} of {} never held, {unsent} chunks not sent (window full); without DDS (encode, put together, policy built): median {floor}",
            encoding.name(),
            lost,
            o.snapshots
        );
    }
    Ok(())
}
