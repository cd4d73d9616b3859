//! Large samples over DDS: which sample sizes RustDDS delivers (every sample, in order) to a
//! peer in another process, and how fast. The writer ([`send`]) publishes, size after size,
//! `samples` messages of `std_msgs/msg/UInt8MultiArray` whose data is `size` bytes, on a
//! topic per size (`/apc_sizes/b{size}`); the reader, run by the peer under test (RustDDS:
//! [`receive`] in another `apc` process; Cyclone DDS and rclpy / Fast DDS: the bridge's
//! `python -m apc_bridge sizes`), says when it has matched every writer (a first line
//! [`READY`]: a volatile reader that matches late starts at the writer's newest sample, which
//! would count discovery as loss), then reports on one line of JSON per size what arrived, and
//! the writer goes on to the next size when that line comes. `apc bench dds-sizes` runs the pair.
//!
//! Each sample's first 8 data bytes are its index (little-endian), the rest a pattern of the
//! index, so a reader checks order and content without trusting the transport.

use super::io;
use crate::config::node::{Durability, QosConfig, Reliability, TopicConfig};
use crate::msgs::{MultiArrayLayout, UInt8MultiArray};
use anyhow::{Context as _, Result, bail};
use futures::StreamExt;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The reader's first line: every subscription has matched its writer.
pub const READY: &str = r#"{"ready":true}"#;

/// How long the writer waits between the reader's [`READY`] and its first sample.
const SETTLE: Duration = Duration::from_millis(500);

/// The topic of one sample size.
pub fn topic(size: usize) -> String {
    format!("/apc_sizes/b{size}")
}

/// The QoS of the size topics: reliable or best effort, volatile, a history that holds every
/// sample of one size (so a reliable writer never drops one to make room).
pub fn qos(reliable: bool, samples: u32) -> QosConfig {
    QosConfig {
        reliability: if reliable {
            Reliability::Reliable
        } else {
            Reliability::BestEffort
        },
        durability: Durability::Volatile,
        depth: samples.max(1) as usize,
    }
}

/// Sample `index` of `size` bytes: the index, then its low byte repeated.
pub fn sample(index: u64, size: usize) -> UInt8MultiArray {
    let mut data = vec![(index & 0xff) as u8; size];
    let head = index.to_le_bytes();
    let n = head.len().min(size);
    data[..n].copy_from_slice(&head[..n]);
    UInt8MultiArray {
        layout: MultiArrayLayout::default(),
        data,
    }
}

/// The index a sample carries, or why it is not one of [`sample`]'s of `size` bytes.
pub fn check(msg: &UInt8MultiArray, size: usize) -> Result<u64, String> {
    if msg.data.len() != size {
        return Err(format!("{} bytes, expected {size}", msg.data.len()));
    }
    let mut head = [0u8; 8];
    let n = head.len().min(size);
    head[..n].copy_from_slice(&msg.data[..n]);
    let index = u64::from_le_bytes(head);
    let fill = (index & 0xff) as u8;
    if msg.data[n..].iter().any(|&b| b != fill) {
        return Err(format!("sample {index}: its content is damaged"));
    }
    Ok(index)
}

/// What a reader saw of one size: one JSON line of its output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SizeReport {
    /// Bytes per sample.
    pub size: usize,
    /// Samples the writer sends.
    pub expected: u32,
    /// Samples that arrived whole (each index once).
    pub received: u32,
    /// Every sample arrived after the one before it.
    pub in_order: bool,
    /// Wall-clock time of the first and the last arrival, in nanoseconds (0 when none).
    pub first_ns: i64,
    pub last_ns: i64,
    /// A damaged or foreign sample, if one came.
    #[serde(default)]
    pub error: Option<String>,
}

/// One size as the writer measured it beside the reader's report.
#[derive(Clone, Debug, PartialEq)]
pub struct SizeResult {
    pub report: SizeReport,
    /// From the writer's first publication to the reader's last arrival.
    pub elapsed: Duration,
}

impl SizeResult {
    /// Every sample arrived, whole and in order.
    pub fn complete(&self) -> bool {
        let r = &self.report;
        r.received == r.expected && r.in_order && r.error.is_none()
    }

    /// Megabytes per second delivered (received bytes over [`SizeResult::elapsed`]).
    pub fn mb_per_s(&self) -> f64 {
        let bytes = self.report.size as f64 * f64::from(self.report.received);
        bytes / self.elapsed.as_secs_f64().max(1e-9) / 1e6
    }
}

/// Publishes `samples` samples of each size in turn on `domain` and collects the reader's
/// report of each from `reports` (its output lines, in order); a size whose report does not
/// come within `per_size` is an error naming it.
pub async fn send(
    domain: u16,
    sizes: &[usize],
    samples: u32,
    reliable: bool,
    per_size: Duration,
    reports: &mut tokio::sync::mpsc::UnboundedReceiver<String>,
) -> Result<Vec<SizeResult>> {
    let (_context, mut node) = io::start_node(domain, "apc_sizes_writer", None)?;
    // Every writer matched on both sides before the first sample.
    let mut publishers = Vec::new();
    for &size in sizes {
        let topic = TopicConfig {
            name: topic(size),
            qos: qos(reliable, samples),
        };
        let publisher = io::publisher::<UInt8MultiArray>(&mut node, &topic)?;
        tokio::time::timeout(per_size, publisher.wait_for_subscription(&node))
            .await
            .with_context(|| format!("no reader subscribed to {} in {per_size:?}", topic.name))?;
        publishers.push(publisher);
    }
    // The reader says when each of its subscriptions has matched its writer.
    let ready = tokio::time::timeout(per_size, reports.recv())
        .await
        .context("the reader never matched every writer")?
        .context("the reader ended before it matched every writer")?;
    if ready.trim() != READY {
        bail!("the reader's first line `{ready}` is not {READY}");
    }
    tokio::time::sleep(SETTLE).await;
    let mut out = Vec::new();
    for (&size, publisher) in sizes.iter().zip(&publishers) {
        let start_ns = io::wall_clock_ns();
        for i in 0..u64::from(samples) {
            publisher
                .async_publish(sample(i, size))
                .await
                .map_err(|e| anyhow::anyhow!("publishing {size} bytes: {e:?}"))?;
        }
        let line = tokio::time::timeout(per_size, reports.recv())
            .await
            .with_context(|| format!("{size} bytes: the reader reported nothing in {per_size:?}"))?
            .with_context(|| format!("{size} bytes: the reader ended before its report"))?;
        let report: SizeReport = serde_json::from_str(&line)
            .with_context(|| format!("{size} bytes: the reader's report `{line}`"))?;
        if report.size != size {
            bail!("the reader reported {} bytes for {size}", report.size);
        }
        let elapsed = Duration::from_nanos((report.last_ns - start_ns).max(0) as u64);
        out.push(SizeResult { report, elapsed });
    }
    Ok(out)
}

/// Reads `samples` samples of each size in turn on `domain` and prints a [`SizeReport`] line
/// for each, once all arrived or `idle` passed without one.
pub async fn receive(
    domain: u16,
    sizes: &[usize],
    samples: u32,
    reliable: bool,
    idle: Duration,
) -> Result<()> {
    use std::io::Write as _;
    let (_context, mut node) = io::start_node(domain, "apc_sizes_reader", None)?;
    // Every topic subscribed first: the writer may move on as soon as a report is out.
    let mut subscriptions = Vec::new();
    for &size in sizes {
        let topic = TopicConfig {
            name: topic(size),
            qos: qos(reliable, samples),
        };
        subscriptions.push(io::subscription::<UInt8MultiArray>(&mut node, &topic)?);
    }
    for s in &subscriptions {
        s.wait_for_publisher(&node).await;
    }
    println!("{READY}");
    for (&size, subscription) in sizes.iter().zip(&subscriptions) {
        let mut report = SizeReport {
            size,
            expected: samples,
            received: 0,
            in_order: true,
            first_ns: 0,
            last_ns: 0,
            error: None,
        };
        let mut seen = vec![false; samples as usize];
        let mut next = 0u64;
        let mut stream = std::pin::pin!(subscription.async_stream());
        let mut deadline = Instant::now() + idle * 4;
        while report.received < samples {
            let left = deadline.saturating_duration_since(Instant::now());
            let Ok(Some(item)) = tokio::time::timeout(left, stream.next()).await else {
                break;
            };
            let Ok((msg, _)) = item else { continue };
            let now = io::wall_clock_ns();
            deadline = Instant::now() + idle;
            match check(&msg, size) {
                Ok(i) if (i as usize) < seen.len() && !seen[i as usize] => {
                    seen[i as usize] = true;
                    report.in_order &= i >= next;
                    next = i + 1;
                    report.received += 1;
                    if report.first_ns == 0 {
                        report.first_ns = now;
                    }
                    report.last_ns = now;
                }
                Ok(i) => {
                    report
                        .error
                        .get_or_insert(format!("sample {i} twice or out of range"));
                }
                Err(e) => {
                    report.error.get_or_insert(e);
                }
            }
        }
        let mut stdout = std::io::stdout().lock();
        writeln!(stdout, "{}", serde_json::to_string(&report)?)?;
        stdout.flush()?;
    }
    Ok(())
}

/// `1k`, `64k`, `4M` (powers of 1024) or plain bytes.
pub fn parse_size(s: &str) -> Result<usize, String> {
    let s = s.trim();
    let (digits, unit) = match s.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((i, _)) => s.split_at(i),
        None => (s, ""),
    };
    let n: usize = digits
        .parse()
        .map_err(|_| format!("`{s}` is not a size (e.g. 1k, 64k, 4M)"))?;
    let scale = match unit {
        "" | "B" => 1,
        "k" | "K" | "kB" | "KiB" => 1 << 10,
        "M" | "MB" | "MiB" => 1 << 20,
        _ => return Err(format!("`{s}`: unknown unit `{unit}` (k or M)")),
    };
    n.checked_mul(scale)
        .filter(|&b| b > 0)
        .ok_or_else(|| format!("`{s}` is not a usable size"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_carries_its_index_and_a_damaged_one_is_named() {
        for size in [1usize, 8, 9, 4096] {
            let s = sample(300, size);
            assert_eq!(s.data.len(), size);
            if size >= 9 {
                assert_eq!(check(&s, size), Ok(300));
            }
            assert!(check(&s, size + 1).unwrap_err().contains("expected"));
        }
        let mut s = sample(7, 100);
        s.data[50] ^= 1;
        assert!(check(&s, 100).unwrap_err().contains("damaged"));
    }

    #[test]
    fn sizes_parse_in_bytes_kibibytes_and_mebibytes() {
        assert_eq!(parse_size("1k"), Ok(1024));
        assert_eq!(parse_size("4M"), Ok(4 << 20));
        assert_eq!(parse_size("1500"), Ok(1500));
        assert!(parse_size("0").is_err());
        assert!(parse_size("3G").unwrap_err().contains("unit"));
        assert!(parse_size("k").is_err());
    }
}
