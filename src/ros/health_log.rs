//! The node's health over a long run, one CSV row per period (`apc run --health-csv FILE`):
//! whether anything drifts while it runs for hours. Each row holds the process's resident
//! memory, the control latency's percentiles over the period (free-running: the control tick
//! through its command handed to DDS; lock-step: the observation complete through its command),
//! the longest gap between two commands to one environment and how many gaps exceeded the
//! watchdog, and the run's counts so far (steps, update rounds or, with a remote learner, the
//! snapshot version acted with, commands, zero commands). Beside the resident memory, the
//! allocator's own account (glibc's `mallinfo2`: bytes in use and bytes free inside its arenas)
//! tells a growing structure (in use grows) from fragmentation (free grows); after a checkpoint
//! the learners hand the free pages back (`apc_core::memory::release_free_memory`).
//!
//! The period's histograms are the node's [`Latency`] (fixed memory), emptied after each row, so
//! a node that runs for days keeps the same footprint. bench/soak.sh reads the rows.

use super::latency::Latency;
use super::run_logs::CsvLog;
use std::path::Path;
use std::time::{Duration, Instant};

/// `--health-csv`'s header line (without the newline).
pub const HEADER: &str = "elapsed_s,steps,update_rounds,commands,zero_commands,control_count,\
control_p50_us,control_p99_us,control_max_us,gap_max_ms,gaps_over_watchdog,watchdog_ms,rss_kb,\
heap_in_use_kb,heap_free_kb,superseded";

/// The gaps between consecutive commands to one environment over the current period.
#[derive(Debug, Default)]
pub struct CommandGaps {
    last: Option<Instant>,
    gaps: Latency,
}

impl CommandGaps {
    /// A command went out at `now`.
    pub fn sent(&mut self, now: Instant) {
        if let Some(last) = self.last.replace(now) {
            self.gaps.record(now.saturating_duration_since(last));
        }
    }

    /// The period's longest gap and the number of gaps longer than `watchdog`; starts a new
    /// period (the last command's time is kept: a gap across two periods counts in the second).
    fn take(&mut self, watchdog: Duration) -> (Option<Duration>, u64) {
        let longest = self.gaps.report().map(|r| Duration::from_micros(r.max_us));
        let over = self.gaps.count_above(watchdog);
        self.gaps.reset();
        (longest, over)
    }
}

/// The run's counts at a row.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Counts {
    /// Steps stored.
    pub steps: u64,
    /// Update rounds (with a remote learner: the snapshot version acted with).
    pub update_rounds: u64,
    /// Commands published.
    pub commands: u64,
    /// Zero commands published.
    pub zero_commands: u64,
    /// Free-running commands superseded before their environment stepped (their steps not
    /// stored).
    pub superseded: u64,
}

/// One row of the health CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Seconds since the log was opened.
    pub elapsed_s: f64,
    /// The run's counts.
    pub counts: Counts,
    /// Control latencies in the period: count, p50, p99, max (µs); `None` without a sample.
    pub control: Option<(u64, u64, u64, u64)>,
    /// The longest gap between two commands to one environment in the period, ms.
    pub gap_max_ms: Option<f64>,
    /// Gaps longer than the watchdog in the period, over every environment.
    pub gaps_over_watchdog: u64,
    /// The watchdog timeout the gaps were held to, ms.
    pub watchdog_ms: u64,
    /// Resident memory, kB (`None` where /proc cannot say).
    pub rss_kb: Option<u64>,
    /// The allocator's bytes in use and free inside its arenas, kB (`None` without glibc).
    pub heap_kb: Option<(u64, u64)>,
}

impl Row {
    /// The row as a CSV line (with its newline); an absent value is an empty field.
    pub fn to_line(&self) -> String {
        let opt = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
        let c = self.counts;
        let (n, p50, p99, max) = match self.control {
            Some((n, p50, p99, max)) => (
                n.to_string(),
                p50.to_string(),
                p99.to_string(),
                max.to_string(),
            ),
            None => ("0".into(), String::new(), String::new(), String::new()),
        };
        format!(
            "{:.1},{},{},{},{},{n},{p50},{p99},{max},{},{},{},{},{},{},{}\n",
            self.elapsed_s,
            c.steps,
            c.update_rounds,
            c.commands,
            c.zero_commands,
            self.gap_max_ms.map_or(String::new(), |g| format!("{g:.2}")),
            self.gaps_over_watchdog,
            self.watchdog_ms,
            opt(self.rss_kb),
            opt(self.heap_kb.map(|h| h.0)),
            opt(self.heap_kb.map(|h| h.1)),
            c.superseded,
        )
    }
}

/// The open health log and the current period's control latencies (the caller keeps the
/// period's clock: the node's event loop).
pub struct HealthLog {
    csv: CsvLog,
    opened: Instant,
    control: Latency,
}

impl HealthLog {
    /// Opens `path` for appending (the header first when it is new).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        Ok(Self {
            csv: CsvLog::open(path, HEADER)?,
            opened: Instant::now(),
            control: Latency::default(),
        })
    }

    /// One control latency (see the module doc).
    pub fn control(&mut self, d: Duration) {
        self.control.record(d);
    }

    /// The period's row from `counts` and every environment's command gaps; starts the next
    /// period. A row that cannot be written is a message for a rate-limited warning.
    pub fn row<'a>(
        &mut self,
        counts: Counts,
        gaps: impl IntoIterator<Item = &'a mut CommandGaps>,
        watchdog: Duration,
    ) -> (Row, Result<(), String>) {
        let (mut longest, mut over) = (None::<Duration>, 0);
        for g in gaps {
            let (l, o) = g.take(watchdog);
            longest = longest.max(l);
            over += o;
        }
        let row = Row {
            elapsed_s: self.opened.elapsed().as_secs_f64(),
            counts,
            control: self
                .control
                .report()
                .map(|r| (r.count, r.p50_us, r.p99_us, r.max_us)),
            gap_max_ms: longest.map(|d| d.as_secs_f64() * 1e3),
            gaps_over_watchdog: over,
            watchdog_ms: u64::try_from(watchdog.as_millis()).unwrap_or(u64::MAX),
            rss_kb: resident_kb(),
            heap_kb: heap_kb(),
        };
        self.control.reset();
        let written = self.csv.append(&row.to_line());
        (row, written)
    }
}

/// `apc learn --health-csv`'s header line (without the newline).
pub const LEARNER_HEADER: &str =
    "elapsed_s,steps,update_rounds,snapshots,inbox_full,rss_kb,heap_in_use_kb,heap_free_kb";

/// `apc learn`'s health log: a row per period with its counts so far (steps stored, update
/// rounds, snapshots published, steps that met a full inbox) and its memory as the node's rows
/// hold it (resident; the allocator's in use and free).
pub struct LearnerHealthLog {
    csv: CsvLog,
    opened: Instant,
}

impl LearnerHealthLog {
    /// Opens `path` for appending (the header first when it is new).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        Ok(Self {
            csv: CsvLog::open(path, LEARNER_HEADER)?,
            opened: Instant::now(),
        })
    }

    /// The row for the counts `(steps, update_rounds, snapshots, inbox_full)`; a row that
    /// cannot be written is a message for a warning.
    pub fn row(&mut self, counts: [u64; 4]) -> Result<(), String> {
        let opt = |x: Option<u64>| x.map(|v| v.to_string()).unwrap_or_default();
        let heap = heap_kb();
        let [steps, rounds, snapshots, inbox_full] = counts;
        self.csv.append(&format!(
            "{:.1},{steps},{rounds},{snapshots},{inbox_full},{},{},{}\n",
            self.opened.elapsed().as_secs_f64(),
            opt(resident_kb()),
            opt(heap.map(|h| h.0)),
            opt(heap.map(|h| h.1)),
        ))
    }
}

/// This process's resident memory in kB (`VmRSS` of /proc/self/status); `None` elsewhere.
pub fn resident_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_rss(&status)
}

/// glibc's allocator: (bytes in use, including its own mmapped blocks; bytes free inside its
/// arenas), in kB, over every arena.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn heap_kb() -> Option<(u64, u64)> {
    // SAFETY: mallinfo2 takes no arguments and returns a plain struct by value.
    let m = unsafe { libc::mallinfo2() };
    Some((
        ((m.uordblks + m.hblkhd) / 1024) as u64,
        (m.fordblks / 1024) as u64,
    ))
}

/// Not glibc: no account.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn heap_kb() -> Option<(u64, u64)> {
    None
}

fn parse_vm_rss(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_measured_between_commands_and_counted_over_the_watchdog() {
        let mut g = CommandGaps::default();
        let t0 = Instant::now();
        // 20 ms apart, then one 150 ms gap, at a 100 ms watchdog
        for i in 0..5 {
            g.sent(t0 + Duration::from_millis(20 * i));
        }
        g.sent(t0 + Duration::from_millis(80 + 150));
        let (longest, over) = g.take(Duration::from_millis(100));
        let longest = longest.unwrap();
        assert!(
            (149_000..=151_000).contains(&longest.as_micros()),
            "{longest:?}"
        );
        assert_eq!(over, 1);
        // The next period starts empty, but a gap from the last command of the one before counts.
        assert_eq!(g.take(Duration::from_millis(100)), (None, 0));
        g.sent(t0 + Duration::from_millis(230 + 40));
        let (longest, over) = g.take(Duration::from_millis(100));
        assert!((39_000..=41_000).contains(&longest.unwrap().as_micros()));
        assert_eq!(over, 0);
    }

    #[test]
    fn a_row_holds_the_periods_percentiles_then_the_next_period_starts_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("health.csv");
        let mut log = HealthLog::open(&path).unwrap();
        for us in 1..=1000u64 {
            log.control(Duration::from_micros(us));
        }
        let mut envs = [CommandGaps::default(), CommandGaps::default()];
        let t0 = Instant::now();
        envs[0].sent(t0);
        envs[0].sent(t0 + Duration::from_millis(30));
        envs[1].sent(t0);
        envs[1].sent(t0 + Duration::from_millis(250));
        let counts = Counts {
            steps: 7,
            update_rounds: 3,
            commands: 4,
            zero_commands: 1,
            superseded: 2,
        };
        let (row, written) = log.row(counts, &mut envs, Duration::from_millis(200));
        written.unwrap();
        assert_eq!(row.control, Some((1000, 500, 990, 1000)));
        assert!(
            (249.0..=251.0).contains(&row.gap_max_ms.unwrap()),
            "{row:?}"
        );
        assert_eq!((row.gaps_over_watchdog, row.watchdog_ms), (1, 200));
        assert_eq!(row.counts, counts);
        let (next, _) = log.row(counts, &mut envs, Duration::from_millis(200));
        assert_eq!(
            (next.control, next.gap_max_ms, next.gaps_over_watchdog),
            (None, None, 0)
        );
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], HEADER);
        assert_eq!(lines.len(), 3);
        let fields: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(fields.len(), HEADER.split(',').count());
        assert_eq!(
            &fields[1..9],
            ["7", "3", "4", "1", "1000", "500", "990", "1000"]
        );
        let gap: f64 = fields[9].parse().unwrap();
        assert!((249.0..=251.0).contains(&gap), "{}", lines[1]);
        assert_eq!(fields[15], "2", "superseded: {}", lines[1]);
        assert_eq!(lines[2].split(',').nth(5), Some("0"));
        if cfg!(target_os = "linux") {
            assert!(row.rss_kb.unwrap() > 1000, "{row:?}");
        }
        if cfg!(all(target_os = "linux", target_env = "gnu")) {
            let (in_use, _) = row.heap_kb.expect("glibc's account");
            assert!(in_use > 0, "{row:?}");
        }
    }

    #[test]
    fn vm_rss_is_read_from_a_proc_status_text() {
        let status = "Name:\tapc\nVmPeak:\t  123 kB\nVmRSS:\t   45678 kB\nThreads:\t9\n";
        assert_eq!(parse_vm_rss(status), Some(45_678));
        assert_eq!(parse_vm_rss("Name:\tapc\n"), None);
    }
}
