//! `apc bench dds-sizes`: the reader of large samples in a child process (another `apc`, or the
//! bridge's Cyclone DDS / rclpy reader), the writer here (`apc_rl::ros::sizes`), a row per size.

use anyhow::{Context, Result, bail};
use std::path::PathBuf;

/// `apc bench dds-sizes`'s options (see `Bench::DdsSizes`).
#[derive(clap::Args, Clone)]
pub struct DdsSizes {
    /// The reader: rustdds, cyclonedds or rclpy.
    #[arg(long, default_value = "rustdds", value_parser = ["rustdds", "cyclonedds", "rclpy"])]
    pub peer: String,
    /// Sample sizes (`1k`, `64k`, `4M`; powers of 1024).
    #[arg(long, value_delimiter = ',', value_parser = apc_rl::ros::sizes::parse_size,
          default_value = "1k,16k,64k,256k,1M,4M,8M")]
    pub sizes: Vec<usize>,
    /// Samples per size.
    #[arg(long, default_value_t = 10)]
    pub samples: u32,
    /// Best effort instead of reliable.
    #[arg(long)]
    pub best_effort: bool,
    /// The reader reports a size once this long passed without a sample.
    #[arg(long, default_value_t = 5.0)]
    pub idle_s: f64,
    /// The DDS domain (default: ROS_DOMAIN_ID or 0).
    #[arg(long)]
    pub domain: Option<u16>,
    /// The Python of the bridge's venv (for the cyclonedds and rclpy readers).
    #[arg(long, default_value = ".venv/bin/python")]
    pub python: PathBuf,
    /// Exit with an error naming every size that lost a sample or arrived out of order.
    #[arg(long)]
    pub strict: bool,
    /// Be the RustDDS reader (run by `--peer rustdds` in a child process).
    #[arg(long, hide = true)]
    pub receive: bool,
}

/// `apc bench dds-sizes`: the reader in a child process, the writer here, a row per size.
pub fn run(o: DdsSizes) -> Result<()> {
    use apc_rl::ros::sizes;
    use std::io::BufRead as _;
    let reliable = !o.best_effort;
    let idle = std::time::Duration::from_secs_f64(o.idle_s.max(0.1));
    let domain = match o.domain {
        Some(d) => d,
        None => apc_rl::ros::domain::domain_from_env()?.unwrap_or(0),
    };
    if o.receive {
        return crate::runtime()?
            .block_on(sizes::receive(domain, &o.sizes, o.samples, reliable, idle));
    }
    let list: Vec<String> = o.sizes.iter().map(usize::to_string).collect();
    let mut child = match o.peer.as_str() {
        "rustdds" => {
            let mut c = std::process::Command::new(std::env::current_exe()?);
            c.args(["bench", "dds-sizes", "--receive"]);
            c
        }
        transport => {
            let mut c = std::process::Command::new(&o.python);
            c.args(["-m", "apc_bridge", "--transport", transport, "sizes"]);
            c
        }
    };
    child
        .arg("--sizes")
        .arg(list.join(","))
        .arg("--samples")
        .arg(o.samples.to_string())
        .arg("--idle-s")
        .arg(idle.as_secs_f64().to_string())
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(std::process::Stdio::piped());
    if !reliable {
        child.arg("--best-effort");
    }
    let mut child = child
        .spawn()
        .with_context(|| format!("cannot start the {} reader", o.peer))?;
    let stdout = child.stdout.take().context("the reader's stdout")?;
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if line.starts_with('{') && tx.send(line).is_err() {
                break;
            }
        }
    });
    // A size's report comes once its last sample or the idle time has passed; discovery first.
    let per_size = idle * 4 + std::time::Duration::from_secs(30);
    let results = crate::runtime()?.block_on(sizes::send(
        domain, &o.sizes, o.samples, reliable, per_size, &mut rx,
    ));
    let status = child.wait();
    let results = results?;
    status.context("the reader")?;
    let qos = if reliable { "reliable" } else { "best effort" };
    println!(
        "RustDDS -> {} ({qos}, {} samples a size, domain {domain})",
        o.peer, o.samples
    );
    println!(
        "{:>10}  {:>9}  {:>8}  {:>9}  {:>10}",
        "size", "delivered", "in order", "MB/s", "ms/sample"
    );
    for r in &results {
        let rep = &r.report;
        let per_sample = r.elapsed.as_secs_f64() * 1e3 / f64::from(rep.received.max(1));
        println!(
            "{:>10}  {:>4}/{:<4}  {:>8}  {:>9.1}  {:>10.2}{}",
            rep.size,
            rep.received,
            rep.expected,
            if rep.in_order { "yes" } else { "no" },
            r.mb_per_s(),
            per_sample,
            rep.error
                .as_ref()
                .map(|e| format!("  ({e})"))
                .unwrap_or_default()
        );
    }
    let lost: Vec<String> = results
        .iter()
        .filter(|r| !r.complete())
        .map(|r| r.report.size.to_string())
        .collect();
    if o.strict && !lost.is_empty() {
        bail!(
            "RustDDS -> {}: not every sample arrived, in order, of {} bytes",
            o.peer,
            lost.join(", ")
        );
    }
    Ok(())
}
