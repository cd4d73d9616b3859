//! The CPU a process spends (user and system time of all its threads, `getrusage`) against the
//! wall time, from a point on: what a robot's computer gives the node, in remote or local mode
//! (`RunSummary::cpu`, `LearnSummary::cpu`).

use std::time::Instant;

/// CPU and wall time over an interval.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CpuUse {
    /// Wall time, seconds.
    pub wall_s: f64,
    /// CPU time of the whole process, seconds.
    pub cpu_s: f64,
    /// `cpu_s / wall_s`: cores' worth (1.0: one core busy throughout).
    pub cores: f64,
}

/// Where an interval started.
#[derive(Clone, Copy, Debug)]
pub struct CpuClock {
    wall: Instant,
    cpu_s: f64,
}

/// This process's CPU time so far, seconds (0 where `getrusage` fails).
fn process_cpu_s() -> f64 {
    // SAFETY: getrusage writes the rusage it is given, which lives for the call.
    unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        if libc::getrusage(libc::RUSAGE_SELF, &raw mut usage) != 0 {
            return 0.0;
        }
        let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        secs(usage.ru_utime) + secs(usage.ru_stime)
    }
}

impl CpuClock {
    /// Starts an interval now.
    pub fn start() -> Self {
        Self {
            wall: Instant::now(),
            cpu_s: process_cpu_s(),
        }
    }

    /// The interval from the start to now.
    pub fn used(&self) -> CpuUse {
        let wall_s = self.wall.elapsed().as_secs_f64();
        let cpu_s = (process_cpu_s() - self.cpu_s).max(0.0);
        CpuUse {
            wall_s,
            cpu_s,
            cores: if wall_s > 0.0 { cpu_s / wall_s } else { 0.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_thread_counts_about_its_wall_time_and_a_sleeping_one_nothing() {
        let clock = CpuClock::start();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let idle = clock.used();
        assert!(idle.wall_s >= 0.2 && idle.cpu_s < 0.1, "{idle:?}");
        let clock = CpuClock::start();
        let until = Instant::now() + std::time::Duration::from_millis(300);
        let mut x = 0u64;
        while Instant::now() < until {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        let busy = clock.used();
        // At least part of a core (the machine may be shared), never more than the cores.
        let cores = std::thread::available_parallelism().map_or(1, usize::from) as f64;
        assert!(busy.cpu_s > 0.05 && busy.cores <= cores + 0.1, "{busy:?}");
    }
}
