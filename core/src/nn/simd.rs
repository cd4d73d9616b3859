//! Which vector instructions the project's own loops run with (`nn::infer`'s layer products,
//! `nn::fast_tanh`, `nn::train`'s Adam and Polyak steps): the build's baseline (SSE2 on
//! x86-64), AVX2 with FMA (x86-64-v3: most Intel Core, Atom from Gracemont on, AMD Zen) or
//! AVX-512F, chosen once at run time from what the CPU has. Each loop is one plain Rust function compiled once per path
//! (`#[target_feature]`), so every path computes the same operations in the same order and gives
//! the baseline's values bit for bit (tested per path on the CPU that runs the tests).
//!
//! `APC_SIMD=baseline | avx2 | avx512` caps the choice (for benchmarks that put the paths side
//! by side); a path the CPU lacks is never taken.

use std::sync::OnceLock;

/// A set of vector instructions the loops are compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Path {
    /// The build's baseline target.
    Baseline,
    /// AVX2 and FMA.
    Avx2,
    /// AVX-512F.
    Avx512,
}

impl Path {
    /// Every path, narrowest first.
    const ALL: [Path; 3] = [Path::Baseline, Path::Avx2, Path::Avx512];

    /// Its name, as `APC_SIMD` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Path::Baseline => "baseline",
            Path::Avx2 => "avx2",
            Path::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run it.
    pub fn is_available(self) -> bool {
        match self {
            Path::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Path::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Every path this CPU can run, baseline first.
    pub fn available() -> Vec<Path> {
        Path::ALL.into_iter().filter(|p| p.is_available()).collect()
    }

    /// The widest path this CPU has, capped by `APC_SIMD` when set (read once per process).
    pub fn best() -> Path {
        static BEST: OnceLock<Path> = OnceLock::new();
        *BEST.get_or_init(|| {
            let cap = std::env::var("APC_SIMD").ok().and_then(|v| Path::parse(&v));
            Path::available()
                .into_iter()
                .filter(|p| cap.is_none_or(|c| *p <= c))
                .max()
                .unwrap_or(Path::Baseline)
        })
    }

    /// The path named `name` (`baseline`, `avx2`, `avx512`).
    pub fn parse(name: &str) -> Option<Path> {
        Path::ALL.into_iter().find(|p| p.name() == name.trim())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_is_always_available_and_the_best_path_is_one_this_cpu_has() {
        let available = Path::available();
        assert_eq!(available.first(), Some(&Path::Baseline));
        assert!(available.contains(&Path::best()));
        for p in Path::ALL {
            assert_eq!(Path::parse(p.name()), Some(p));
        }
        assert_eq!(Path::parse("sse9"), None);
    }
}
