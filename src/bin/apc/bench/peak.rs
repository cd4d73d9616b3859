//! The machine's fused multiply-add peak: a loop of independent FMAs on registers only (no
//! memory traffic), on the widest vectors each instruction-set path has (AVX-512F 16 lanes,
//! AVX2 + FMA 8 lanes), on one thread and on several. No matrix product can run faster; `apc
//! bench sac-update` reports the update's rate as a share of it.
//!
//! Written here rather than taken from a crate: the probe is a dozen intrinsics, and what it
//! must show is this CPU's own limit under the same compiler.

use std::time::Instant;

/// Independent accumulators: more than an FMA's latency times the FMA units (4 x 2 on the x86
/// cores of this kind), so the loop is bound by throughput, not by a dependency chain.
const CHAINS: usize = 12;

/// Where accumulator `chain` starts: each a different value, so that the compiler cannot merge
/// the chains into one (identical chains are one computation to it).
fn start(seed: f32, chain: usize) -> f32 {
    seed + 0.001 * chain as f32
}

/// `x = x * a + b` repeated `iters` times from `seed`: the plain reference of one lane of one
/// accumulator of the vector probes.
#[cfg(test)]
fn reference(iters: u64, seed: f32) -> f32 {
    let (a, b) = (MUL, ADD);
    let mut x = seed;
    for _ in 0..iters {
        x = x.mul_add(a, b);
    }
    x
}

const MUL: f32 = 0.999_999;
const ADD: f32 = 1e-7;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{ADD, CHAINS, MUL, start};
    use std::arch::x86_64::*;

    /// Each accumulator's last lane after `iters` rounds (all lanes of one agree).
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn avx2(iters: u64, seed: f32) -> [f32; CHAINS] {
        let (a, b) = (_mm256_set1_ps(MUL), _mm256_set1_ps(ADD));
        let mut acc: [__m256; CHAINS] = std::array::from_fn(|c| _mm256_set1_ps(start(seed, c)));
        for _ in 0..iters {
            for x in acc.iter_mut() {
                *x = _mm256_fmadd_ps(*x, a, b);
            }
        }
        acc.map(|x| {
            let mut lanes = [0.0f32; 8];
            // SAFETY: `lanes` holds the 8 floats the store writes.
            unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), x) };
            lanes[7]
        })
    }

    /// [`avx2`] on 16 lanes.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn avx512(iters: u64, seed: f32) -> [f32; CHAINS] {
        let (a, b) = (_mm512_set1_ps(MUL), _mm512_set1_ps(ADD));
        let mut acc: [__m512; CHAINS] = std::array::from_fn(|c| _mm512_set1_ps(start(seed, c)));
        for _ in 0..iters {
            for x in acc.iter_mut() {
                *x = _mm512_fmadd_ps(*x, a, b);
            }
        }
        acc.map(|x| {
            let mut lanes = [0.0f32; 16];
            // SAFETY: `lanes` holds the 16 floats the store writes.
            unsafe { _mm512_storeu_ps(lanes.as_mut_ptr(), x) };
            lanes[15]
        })
    }
}

/// A vector path of the probe.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Width {
    Avx2,
    Avx512,
}

impl Width {
    /// f32 lanes per register.
    pub fn lanes(self) -> usize {
        match self {
            Width::Avx2 => 8,
            Width::Avx512 => 16,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Width::Avx2 => "AVX2 + FMA",
            Width::Avx512 => "AVX-512F",
        }
    }

    /// The paths this CPU runs.
    pub fn available() -> Vec<Width> {
        let mut out = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                out.push(Width::Avx2);
            }
            if is_x86_feature_detected!("avx512f") {
                out.push(Width::Avx512);
            }
        }
        out
    }

    /// The probe on this path: each accumulator's last lane after `iters` rounds. `None` where
    /// the CPU lacks the path.
    pub fn run(self, iters: u64, seed: f32) -> Option<[f32; CHAINS]> {
        if !Width::available().contains(&self) {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has the features the function is compiled for (checked above).
        unsafe {
            return Some(match self {
                Width::Avx2 => x86::avx2(iters, seed),
                Width::Avx512 => x86::avx512(iters, seed),
            });
        }
        #[allow(unreachable_code)]
        None
    }
}

/// The FMA rate of `width` on `threads` threads at once, in GFLOP/s (an FMA is 2 flops), over
/// about `seconds` of work per thread.
pub fn gflops(width: Width, threads: usize, seconds: f64) -> Option<f64> {
    width.run(1000, 1.0)?;
    // Calibrate on one thread, then run every thread the same count.
    let mut iters = 1u64 << 16;
    loop {
        let start = Instant::now();
        std::hint::black_box(width.run(iters, 1.0));
        let took = start.elapsed().as_secs_f64();
        if took > seconds / 4.0 {
            iters = ((iters as f64) * seconds / took) as u64;
            break;
        }
        iters *= 4;
    }
    let start = Instant::now();
    std::thread::scope(|s| {
        for t in 0..threads {
            s.spawn(move || std::hint::black_box(width.run(iters, 1.0 + t as f32)));
        }
    });
    let took = start.elapsed().as_secs_f64();
    let flops = 2.0 * (iters as f64) * (CHAINS * width.lanes() * threads) as f64;
    Some(flops / took / 1e9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_path_this_cpu_runs_computes_the_plain_loop_s_value() {
        for width in Width::available() {
            for (iters, seed) in [(0, 0.5), (1, 2.0), (1000, -3.0), (12_345, 1.0)] {
                let got = width.run(iters, seed).unwrap();
                for (c, &g) in got.iter().enumerate() {
                    let want = reference(iters, start(seed, c));
                    assert_eq!(g, want, "{width:?}, chain {c}, {iters} rounds");
                }
            }
        }
    }
}
