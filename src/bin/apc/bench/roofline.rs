//! The roofline of one SAC update: the matrix products it is made of (`sac::products`) at their
//! own shapes, timed with the gemm crate (the library the flex backend multiplies with, at the
//! same instruction-set level), on one thread and on every thread. Their summed time is the floor
//! an update that did nothing but multiply would reach at gemm's speed; the machine's own limit
//! is the FMA peak (`peak`). `apc bench sac-update` reports the update against both.
//!
//! [`layouts`] puts each product in the update's own layout (an operand stored transposed in a
//! backward pass) through gemm and through the project's `nn::matmul` side by side.
//!
//! Written here rather than taken from a crate: what is timed is gemm itself, and the shape list
//! is this project's SAC update.

use std::time::Instant;

use apc_rl::sac::products::Matmul;

/// `c = a b` for row-major `a` `[m, k]` (stored `[k, m]` when `a_t`), `b` `[k, n]` (stored
/// `[n, k]` when `b_t`), `c` `[m, n]`, with gemm on `threads` threads.
fn multiply(
    a: &[f32],
    b: &[f32],
    c: &mut [f32],
    (m, k, n): (usize, usize, usize),
    (a_t, b_t): (bool, bool),
    threads: usize,
) {
    assert!(a.len() == m * k && b.len() == k * n && c.len() == m * n);
    let parallelism = if threads == 1 {
        gemm::Parallelism::None
    } else {
        gemm::Parallelism::Rayon(threads)
    };
    let (a_cs, a_rs) = if a_t { (m, 1) } else { (1, k) };
    let (b_cs, b_rs) = if b_t { (k, 1) } else { (1, n) };
    // SAFETY: the three buffers have the sizes of their shapes (checked above), the strides
    // address them in their layouts, and `c` does not alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

fn operands(m: usize, k: usize, n: usize) -> (Vec<f32>, Vec<f32>) {
    (
        (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect(),
        (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect(),
    )
}

/// Seconds per product of shape `[m, k] x [k, n]` with gemm on `threads` threads (0: all).
pub fn time_matmul(m: usize, k: usize, n: usize, threads: usize, reps: usize) -> f64 {
    let (a, b) = operands(m, k, n);
    let mut c = vec![0.0f32; m * n];
    for _ in 0..3 {
        multiply(&a, &b, &mut c, (m, k, n), (false, false), threads);
    }
    let start = Instant::now();
    for _ in 0..reps {
        multiply(&a, &b, &mut c, (m, k, n), (false, false), threads);
    }
    std::hint::black_box(&c);
    start.elapsed().as_secs_f64() / reps as f64
}

/// One product of the update in its own layout, timed with gemm alone and with the project's
/// `nn::matmul` (which hands a backward product to `nn::panel` on a vector path), on one thread,
/// the two alternated in rounds so that a drift of the machine's speed falls on both.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    pub mm: Matmul,
    /// Seconds per product with gemm.
    pub gemm: f64,
    /// Seconds per product with `nn::matmul`.
    pub own: f64,
}

/// [`Layout`] for every product of `matmuls`, `reps` calls a round, 10 rounds.
pub fn layouts(matmuls: &[Matmul], reps: usize) -> Vec<Layout> {
    use apc_rl::nn::matmul::{Product, matmul};
    matmuls
        .iter()
        .map(|&mm| {
            let (m, k, n) = (mm.m, mm.k, mm.n);
            let (a, b) = operands(m, k, n);
            let mut c = vec![0.0f32; m * n];
            let p = Product::new(m, k, n).a_t(mm.a_t).b_t(mm.b_t);
            let (mut gemm_s, mut own_s) = (0.0, 0.0);
            for round in 0..11 {
                let start = Instant::now();
                for _ in 0..reps {
                    multiply(&a, &b, &mut c, (m, k, n), (mm.a_t, mm.b_t), 1);
                }
                let g = start.elapsed().as_secs_f64();
                let start = Instant::now();
                for _ in 0..reps {
                    matmul(&mut c, &a, &b, p);
                }
                let o = start.elapsed().as_secs_f64();
                // the first round warms both up
                if round > 0 {
                    gemm_s += g;
                    own_s += o;
                }
            }
            std::hint::black_box(&c);
            let calls = (10 * reps) as f64;
            Layout {
                mm,
                gemm: gemm_s / calls,
                own: own_s / calls,
            }
        })
        .collect()
}

/// The floor of one update from its products, timed on `threads` threads (0: all).
#[derive(Clone, Copy, Debug)]
pub struct Floor {
    /// Floating-point operations of the update's products.
    pub flops: f64,
    /// Their summed time in seconds.
    pub seconds: f64,
}

impl Floor {
    /// The products' rate in GFLOP/s.
    pub fn gflops(&self) -> f64 {
        self.flops / self.seconds / 1e9
    }
}

/// Times every product of `matmuls` (`reps` calls each).
pub fn floor(matmuls: &[Matmul], threads: usize, reps: usize) -> Floor {
    let mut f = Floor {
        flops: 0.0,
        seconds: 0.0,
    };
    for mm in matmuls {
        f.flops += mm.flops() * mm.count as f64;
        f.seconds += time_matmul(mm.m, mm.k, mm.n, threads, reps) * mm.count as f64;
    }
    f
}

/// The same products as [`floor`] as the `sac.precision: bf16` update runs them: on AMX tiles
/// (`nn::amx`, operands packed from their stored layouts) where [`amx::worth`] says so, the
/// rest in f32 on one thread. `None` where this machine has no AMX tiles.
///
/// [`amx::worth`]: apc_rl::nn::amx::worth
pub fn floor_bf16(matmuls: &[Matmul], reps: usize) -> Option<Floor> {
    use apc_rl::nn::amx;
    if !amx::available() {
        return None;
    }
    let mut f = Floor {
        flops: 0.0,
        seconds: 0.0,
    };
    for mm in matmuls {
        f.flops += mm.flops() * mm.count as f64;
        let seconds = if amx::worth(mm.m, mm.k, mm.n) {
            let (a, b) = operands(mm.m, mm.k, mm.n);
            let mut c = vec![0.0f32; mm.m * mm.n];
            let p = amx::Product::new(mm.m, mm.k, mm.n).a_t(mm.a_t).b_t(mm.b_t);
            for _ in 0..3 {
                amx::matmul(&mut c, &a, &b, p);
            }
            let start = Instant::now();
            for _ in 0..reps {
                amx::matmul(&mut c, &a, &b, p);
            }
            std::hint::black_box(&c);
            start.elapsed().as_secs_f64() / reps as f64
        } else {
            time_matmul(mm.m, mm.k, mm.n, 1, reps)
        };
        if std::env::var_os("APC_ROOFLINE_SHAPES").is_some() {
            eprintln!("{mm:?}: {:.1} us", 1e6 * seconds);
        }
        f.seconds += seconds * mm.count as f64;
    }
    Some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_multiplies_as_a_plain_loop_does() {
        // The product timed, checked against a plain triple loop in each layout, on one thread and
        // on two.
        let (m, k, n) = (5, 7, 3);
        let (a, b) = operands(m, k, n);
        for threads in [1, 2] {
            for (a_t, b_t) in [(false, false), (true, false), (false, true)] {
                let mut c = vec![0.0f32; m * n];
                multiply(&a, &b, &mut c, (m, k, n), (a_t, b_t), threads);
                let mut want = vec![0.0f32; m * n];
                let p = apc_rl::nn::matmul::Product::new(m, k, n).a_t(a_t).b_t(b_t);
                apc_rl::nn::matmul::plain_matmul(&mut want, &a, &b, p, |x| x);
                for (got, want) in c.iter().zip(&want) {
                    assert!((got - want).abs() < 1e-5, "a_t {a_t} b_t {b_t}");
                }
            }
        }
        assert!(time_matmul(m, k, n, 1, 2) > 0.0);
    }
}
