//! The node's CPU wake-up latency request (`node.cpu_dma_latency_us`): Linux PM QoS through
//! `/dev/cpu_dma_latency`. While the file stays open with a value written to it, the kernel's
//! idle governor keeps every CPU out of idle states that take longer than that to leave; with 0
//! the CPUs poll when idle instead of halting (on a VM's `haltpoll` driver the vCPU then never
//! halts, so the host never takes its core away). This is what real-time tuning does for a
//! control loop that sleeps between observations (tuned's latency-performance profile, the ROS 2
//! real-time guides); it costs the power of CPUs that spin instead of sleeping.
//!
//! No crate wraps this one file; it is four bytes written and a file kept open, so it is here.

use std::fs::File;
use std::path::Path;

/// Linux's PM QoS file for CPU wake-up latency.
pub const PM_QOS_FILE: &str = "/dev/cpu_dma_latency";

/// A held request: the open file; dropping it withdraws the request.
#[derive(Debug)]
pub struct WakeLatency {
    _file: File,
}

/// Asks that no CPU take longer than `us` microseconds to wake, for as long as the returned
/// value lives. Fails (with the file named) where the file is missing (not Linux, no PM QoS)
/// or not writable (it needs root, or a udev rule granting the node's user write access).
pub fn request(us: u32) -> std::io::Result<WakeLatency> {
    request_at(Path::new(PM_QOS_FILE), us)
}

fn request_at(path: &Path, us: u32) -> std::io::Result<WakeLatency> {
    use std::io::Write as _;
    let value = i32::try_from(us).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{us} us is beyond what {} takes (i32)", path.display()),
        )
    })?;
    let named =
        |e: std::io::Error| std::io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(named)?;
    file.write_all(&value.to_ne_bytes()).map_err(named)?;
    Ok(WakeLatency { _file: file })
}

/// The latency in force now (the smallest request held by any process), where readable.
pub fn current() -> std::io::Result<i32> {
    let bytes = std::fs::read(PM_QOS_FILE)?;
    let four: [u8; 4] = bytes
        .get(..4)
        .and_then(|b| b.try_into().ok())
        .ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{PM_QOS_FILE}: {} bytes, not 4", bytes.len()),
            )
        })?;
    Ok(i32::from_ne_bytes(four))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_request_is_in_force_until_dropped() {
        let before = match current() {
            Ok(v) => v,
            Err(e) => {
                eprintln!("skipped: {PM_QOS_FILE} cannot be read here ({e})");
                return;
            }
        };
        let held = match request(0) {
            Ok(h) => h,
            Err(e) => {
                eprintln!("skipped: {PM_QOS_FILE} cannot be written here ({e})");
                return;
            }
        };
        assert_eq!(current().unwrap(), 0, "the request is in force");
        drop(held);
        // another process may hold a request of its own; ours is gone either way
        let after = current().unwrap();
        assert!(
            after > 0 || before == 0,
            "withdrawn: {after} (was {before})"
        );
    }

    #[test]
    fn a_missing_file_or_a_value_beyond_i32_is_an_error_that_names_the_file() {
        let missing = Path::new("/nonexistent/cpu_dma_latency");
        let e = request_at(missing, 0).unwrap_err();
        assert!(
            e.to_string().contains("/nonexistent/cpu_dma_latency"),
            "{e}"
        );
        let e = request_at(missing, u32::MAX).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
        assert!(e.to_string().contains("i32"), "{e}");
    }
}
