//! Which vector instructions the project's own loops run with (`nn::infer`'s layer products,
//! `nn::fast_tanh`, `nn::dense`'s backward loops, `nn::train`'s Adam and Polyak steps, and the
//! `nn::panel` products): the build's baseline (SSE2 on x86-64), AVX2 with FMA (x86-64-v3: most
//! Intel Core, Atom from Gracemont on, AMD Zen) or AVX-512F, chosen once at run time from what
//! the CPU has. Each elementwise loop is one plain Rust function compiled once per path
//! (`on_every_path!`, `#[target_feature]`), so every path computes the same operations in the
//! same order and gives the baseline's values bit for bit (tested per path on the CPU that runs
//! the tests); `nn::panel` writes its two paths' kernels out and holds them to one scalar chain.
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

/// `$vis fn $name(path: Path, args..)`: `$plain(args..)` (an `#[inline(always)]` plain Rust
/// loop) compiled for `path`'s instructions, the baseline's where this CPU lacks `path`. Every
/// path computes the same operations in the same order (the loop forms no fused multiply-add),
/// so every path gives the baseline's values bit for bit.
macro_rules! on_every_path {
    ($(#[$doc:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) = $plain:path;) => {
        $(#[$doc])*
        $vis fn $name(path: $crate::nn::simd::Path, $($arg: $ty),*) {
            /// The loop compiled for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            unsafe fn avx512($($arg: $ty),*) {
                $plain($($arg),*)
            }
            /// The loop compiled for AVX2 and FMA.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            unsafe fn avx2($($arg: $ty),*) {
                $plain($($arg),*)
            }
            match path {
                // SAFETY: the CPU has the path's instructions, checked in the guard.
                #[cfg(target_arch = "x86_64")]
                $crate::nn::simd::Path::Avx512 if path.is_available() => unsafe { avx512($($arg),*) },
                // SAFETY: likewise.
                #[cfg(target_arch = "x86_64")]
                $crate::nn::simd::Path::Avx2 if path.is_available() => unsafe { avx2($($arg),*) },
                _ => $plain($($arg),*),
            }
        }
    };
}
pub(crate) use on_every_path;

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
