//! The project's own f32 matrix product for the backward passes' large products, `x^T · d` and
//! `d · W^T` (`nn::matmul` hands them here on the AVX-512F and the AVX2 + FMA paths, and to gemm
//! on the baseline, for narrow outputs and for the forward passes): `c (+)= a · b` with `b`
//! copied, block by block, into panels of a few columns that stay in the first-level cache, and
//! a register tile of `c` (12 rows x 32 columns in AVX-512 vectors, 6 x 16 in AVX2's) summed
//! over the panel's rows with one fused multiply-add each.
//!
//! Why by hand: gemm packs `W^T` (a backward pass's `d · W^T`) one scalar at a time, and at the
//! update's shapes its backward products ran slower than its forward ones (docs/PERFORMANCE.md);
//! here a panel of `b` is a vector copy, or a transpose in 8 x 8 register blocks when `b` is
//! stored transposed, and the rows of `a` are read where they lie (stored transposed too,
//! `x^T · d`).
//!
//! Every element of `c` is one chain of fused multiply-adds over `k` in order, from zero (or from
//! its value, accumulating), whatever the path, tile or block: the two paths give the same
//! values bit for bit, and those of a scalar chain of `f32::mul_add` (tested).

use super::matmul::Product;
use super::simd::Path;
use std::cell::RefCell;

/// The rows of `b` one panel holds (its columns x this x 4 bytes stay in the first-level cache).
const KC: usize = 256;

/// Whether the product goes to these kernels on `path`: a backward pass's (an operand stored
/// transposed) with outputs at least a vector wide, on a vector path. The forward passes'
/// products, narrower outputs and the baseline stay with gemm, which is as fast there
/// (docs/PERFORMANCE.md).
pub(crate) fn takes(path: Path, p: &Product) -> bool {
    matches!(path, Path::Avx2 | Path::Avx512)
        && path.is_available()
        && (p.a_t || p.b_t)
        && p.n >= 16
        && p.k > 0
}

thread_local! {
    /// One panel of `b`, kept per thread from one product to the next.
    static PANEL: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Rows `first .. first + p.m` of the product whose `a` has `m_all` rows, into the `p.m * p.n`
/// elements at `c`, on `path` (which [`takes`] the product).
///
/// # Safety
/// `c` must address `p.m * p.n` writable elements that nothing else reads or writes meanwhile
/// (initialised ones when `p.accumulate`); `a` and `b` must hold their whole shapes; `path` must
/// be available on this CPU.
pub(crate) unsafe fn rows(
    path: Path,
    c: *mut f32,
    a: &[f32],
    first: usize,
    b: &[f32],
    p: Product,
    m_all: usize,
) {
    let (a_start, a_rs, a_ps) = if p.a_t {
        (first, 1, m_all)
    } else {
        (first * p.k, p.k, 1)
    };
    debug_assert!(p.m == 0 || a_start + (p.m - 1) * a_rs + (p.k - 1) * a_ps < a.len());
    debug_assert_eq!(b.len(), p.k * p.n);
    let op = Operands {
        // SAFETY: row `first` of `a` (column `first` when stored transposed) lies inside `a`,
        // whose shape holds rows `first .. first + p.m` (the caller's contract, `p.m > 0`).
        a: unsafe { a.as_ptr().add(a_start) },
        a_rs,
        a_ps,
        b: b.as_ptr(),
        c,
        p,
    };
    PANEL.with(|panel| {
        let mut panel = panel.borrow_mut();
        match path {
            // SAFETY: the caller's contract; the CPU has the path (`takes`).
            #[cfg(target_arch = "x86_64")]
            Path::Avx512 => unsafe { x86::product_avx512(&op, &mut panel) },
            // SAFETY: likewise.
            #[cfg(target_arch = "x86_64")]
            Path::Avx2 => unsafe { x86::product_avx2(&op, &mut panel) },
            _ => unreachable!("panel products run on a vector path"),
        }
    });
}

/// One product's operands as the kernels read them: `a(i, q)` at `a + i * a_rs + q * a_ps`,
/// `b` as `p` stores it, `c` row-major `[p.m, p.n]`.
struct Operands {
    a: *const f32,
    a_rs: usize,
    a_ps: usize,
    b: *const f32,
    c: *mut f32,
    p: Product,
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{KC, Operands};
    use std::arch::x86_64::*;

    /// Copies rows `q0 .. q0 + kc` of `b`'s columns `j0 .. j0 + cols` into `panel` (`kc` rows
    /// of `nr`, the columns past `cols` zero), `b` stored `[k, n]`, or `[n, k]` when `b_t`
    /// (then in 8 x 8 blocks transposed in registers).
    #[target_feature(enable = "avx2")]
    unsafe fn pack(
        op: &Operands,
        panel: &mut [f32],
        nr: usize,
        q0: usize,
        kc: usize,
        j0: usize,
        cols: usize,
    ) {
        let (k, n) = (op.p.k, op.p.n);
        let dst = panel.as_mut_ptr();
        if !op.p.b_t {
            for q in 0..kc {
                // SAFETY: row q0 + q of b, columns j0 .. j0 + cols, are in bounds; the panel
                // holds kc rows of nr.
                unsafe {
                    let src = op.b.add((q0 + q) * n + j0);
                    std::ptr::copy_nonoverlapping(src, dst.add(q * nr), cols);
                    std::ptr::write_bytes(dst.add(q * nr + cols), 0, nr - cols);
                }
            }
            return;
        }
        // b(q, j) = stored[j * k + q]
        // SAFETY: called for q < kc and j < cols only: inside the block, inside b.
        let at = |q: usize, j: usize| unsafe { *op.b.add((j0 + j) * k + q0 + q) };
        let full_j = cols - cols % 8;
        let full_q = kc - kc % 8;
        for jb in (0..full_j).step_by(8) {
            for qb in (0..full_q).step_by(8) {
                // SAFETY: rows j0 + jb .. + 8 of the stored b, columns q0 + qb .. + 8, are in
                // bounds; the panel's rows qb .. qb + 8 hold columns jb .. jb + 8.
                unsafe {
                    let src = op.b.add((j0 + jb) * k + q0 + qb);
                    let r: [__m256; 8] = std::array::from_fn(|i| _mm256_loadu_ps(src.add(i * k)));
                    let t0 = _mm256_unpacklo_ps(r[0], r[1]);
                    let t1 = _mm256_unpackhi_ps(r[0], r[1]);
                    let t2 = _mm256_unpacklo_ps(r[2], r[3]);
                    let t3 = _mm256_unpackhi_ps(r[2], r[3]);
                    let t4 = _mm256_unpacklo_ps(r[4], r[5]);
                    let t5 = _mm256_unpackhi_ps(r[4], r[5]);
                    let t6 = _mm256_unpacklo_ps(r[6], r[7]);
                    let t7 = _mm256_unpackhi_ps(r[6], r[7]);
                    let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
                    let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
                    let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
                    let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
                    let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
                    let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
                    let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
                    let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
                    let o = [
                        _mm256_permute2f128_ps::<0x20>(s0, s4),
                        _mm256_permute2f128_ps::<0x20>(s1, s5),
                        _mm256_permute2f128_ps::<0x20>(s2, s6),
                        _mm256_permute2f128_ps::<0x20>(s3, s7),
                        _mm256_permute2f128_ps::<0x31>(s0, s4),
                        _mm256_permute2f128_ps::<0x31>(s1, s5),
                        _mm256_permute2f128_ps::<0x31>(s2, s6),
                        _mm256_permute2f128_ps::<0x31>(s3, s7),
                    ];
                    for (i, v) in o.into_iter().enumerate() {
                        _mm256_storeu_ps(dst.add((qb + i) * nr + jb), v);
                    }
                }
            }
            for q in full_q..kc {
                for j in jb..jb + 8 {
                    panel[q * nr + j] = at(q, j);
                }
            }
        }
        for q in 0..kc {
            for j in full_j..nr {
                panel[q * nr + j] = if j < cols { at(q, j) } else { 0.0 };
            }
        }
    }

    /// The product's walk over its blocks, one path's tiles: `nr` columns a panel, at most
    /// `mr` rows a tile, `masks(cols)` the columns a panel of `cols` writes, `tile(rows, tile,
    /// masks)` one tile of `rows` rows. Inlined into each path's function, so that it is
    /// compiled with that path's instructions.
    ///
    /// # Safety
    /// The caller's contract of [`super::rows`]; `tile` must handle 1 ..= `mr` rows.
    #[inline(always)]
    unsafe fn walk<M: Copy>(
        op: &Operands,
        panel: &mut Vec<f32>,
        (nr, mr): (usize, usize),
        masks: impl Fn(usize) -> M,
        tile: impl Fn(usize, &Tile, M),
    ) {
        let p = op.p;
        panel.resize(KC * nr, 0.0);
        for j0 in (0..p.n).step_by(nr) {
            let cols = (p.n - j0).min(nr);
            let m = masks(cols);
            for q0 in (0..p.k).step_by(KC) {
                let kc = (p.k - q0).min(KC);
                // SAFETY: the block is inside b; the panel holds KC rows of nr.
                unsafe { pack(op, panel, nr, q0, kc, j0, cols) };
                let load_c = p.accumulate || q0 > 0;
                let mut i0 = 0;
                while i0 < p.m {
                    let rows = (p.m - i0).min(mr);
                    // SAFETY: rows i0 .. i0 + rows of a from column q0, of c from column j0.
                    let t = unsafe {
                        Tile {
                            a: op.a.add(i0 * op.a_rs + q0 * op.a_ps),
                            a_rs: op.a_rs,
                            a_ps: op.a_ps,
                            b: panel.as_ptr(),
                            c: op.c.add(i0 * p.n + j0),
                            ldc: p.n,
                            kc,
                            load_c,
                        }
                    };
                    tile(rows, &t, m);
                    i0 += rows;
                }
            }
        }
    }

    /// The product with 12 x 32 tiles in AVX-512 vectors.
    #[target_feature(enable = "avx512f,avx2")]
    pub(super) unsafe fn product_avx512(op: &Operands, panel: &mut Vec<f32>) {
        let masks = |cols: usize| {
            let mask = if cols == 32 {
                u32::MAX
            } else {
                (1u32 << cols) - 1
            };
            (mask as u16, (mask >> 16) as u16)
        };
        // SAFETY (the tiles): the walk's tile pointers address its rows and the panel, and
        // this function's caller has AVX-512F.
        let tile = |rows: usize, t: &Tile, m: (u16, u16)| unsafe {
            match rows {
                12 => tile512::<12>(t, m),
                11 => tile512::<11>(t, m),
                10 => tile512::<10>(t, m),
                9 => tile512::<9>(t, m),
                8 => tile512::<8>(t, m),
                7 => tile512::<7>(t, m),
                6 => tile512::<6>(t, m),
                5 => tile512::<5>(t, m),
                4 => tile512::<4>(t, m),
                3 => tile512::<3>(t, m),
                2 => tile512::<2>(t, m),
                _ => tile512::<1>(t, m),
            }
        };
        // SAFETY: the caller's contract.
        unsafe { walk(op, panel, (32, 12), masks, tile) }
    }

    /// The product with 6 x 16 tiles in AVX2 vectors.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn product_avx2(op: &Operands, panel: &mut Vec<f32>) {
        let masks = |cols: usize| {
            let lanes: [i32; 16] = std::array::from_fn(|l| if l < cols { -1 } else { 0 });
            // SAFETY: each load reads 8 of the 16 lanes.
            unsafe {
                (
                    _mm256_loadu_si256(lanes.as_ptr().cast()),
                    _mm256_loadu_si256(lanes.as_ptr().add(8).cast()),
                )
            }
        };
        // SAFETY (the tiles): as in `product_avx512`, on AVX2 and FMA.
        let tile = |rows: usize, t: &Tile, m: (__m256i, __m256i)| unsafe {
            match rows {
                6 => tile256::<6>(t, m),
                5 => tile256::<5>(t, m),
                4 => tile256::<4>(t, m),
                3 => tile256::<3>(t, m),
                2 => tile256::<2>(t, m),
                _ => tile256::<1>(t, m),
            }
        };
        // SAFETY: the caller's contract.
        unsafe { walk(op, panel, (16, 6), masks, tile) }
    }

    /// One register tile: `a`'s rows from its block's first column, the panel, `c`'s rows from
    /// the panel's first column.
    struct Tile {
        a: *const f32,
        a_rs: usize,
        a_ps: usize,
        b: *const f32,
        c: *mut f32,
        ldc: usize,
        kc: usize,
        load_c: bool,
    }

    /// `R` rows x 32 columns of `c` (the columns past the masks' untouched) over the panel.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn tile512<const R: usize>(t: &Tile, (m0, m1): (u16, u16)) {
        let mut acc = [[_mm512_setzero_ps(); 2]; R];
        // SAFETY (the whole body): the tile's pointers address R rows of a over kc columns, kc
        // rows of 32 in the panel, and R rows of c with the masks' columns.
        unsafe {
            if t.load_c {
                for (r, acc) in acc.iter_mut().enumerate() {
                    acc[0] = _mm512_maskz_loadu_ps(m0, t.c.add(r * t.ldc));
                    acc[1] = _mm512_maskz_loadu_ps(m1, t.c.add(r * t.ldc + 16));
                }
            }
            let (mut a, mut b) = (t.a, t.b);
            for _ in 0..t.kc {
                let b0 = _mm512_loadu_ps(b);
                let b1 = _mm512_loadu_ps(b.add(16));
                for (r, acc) in acc.iter_mut().enumerate() {
                    let x = _mm512_set1_ps(*a.add(r * t.a_rs));
                    acc[0] = _mm512_fmadd_ps(x, b0, acc[0]);
                    acc[1] = _mm512_fmadd_ps(x, b1, acc[1]);
                }
                a = a.add(t.a_ps);
                b = b.add(32);
            }
            for (r, acc) in acc.iter().enumerate() {
                _mm512_mask_storeu_ps(t.c.add(r * t.ldc), m0, acc[0]);
                _mm512_mask_storeu_ps(t.c.add(r * t.ldc + 16), m1, acc[1]);
            }
        }
    }

    /// `R` rows x 16 columns of `c` (the columns past the masks' untouched) over the panel.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn tile256<const R: usize>(t: &Tile, (m0, m1): (__m256i, __m256i)) {
        let mut acc = [[_mm256_setzero_ps(); 2]; R];
        // SAFETY (the whole body): as in `tile512`, with 16-column panel rows.
        unsafe {
            if t.load_c {
                for (r, acc) in acc.iter_mut().enumerate() {
                    acc[0] = _mm256_maskload_ps(t.c.add(r * t.ldc), m0);
                    acc[1] = _mm256_maskload_ps(t.c.add(r * t.ldc + 8), m1);
                }
            }
            let (mut a, mut b) = (t.a, t.b);
            for _ in 0..t.kc {
                let b0 = _mm256_loadu_ps(b);
                let b1 = _mm256_loadu_ps(b.add(8));
                for (r, acc) in acc.iter_mut().enumerate() {
                    let x = _mm256_broadcast_ss(&*a.add(r * t.a_rs));
                    acc[0] = _mm256_fmadd_ps(x, b0, acc[0]);
                    acc[1] = _mm256_fmadd_ps(x, b1, acc[1]);
                }
                a = a.add(t.a_ps);
                b = b.add(16);
            }
            for (r, acc) in acc.iter().enumerate() {
                _mm256_maskstore_ps(t.c.add(r * t.ldc), m0, acc[0]);
                _mm256_maskstore_ps(t.c.add(r * t.ldc + 8), m1, acc[1]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::matmul::plain_matmul;
    use crate::nn::matmul::tests::close;
    use crate::rng::{normal_vec, stream};

    /// `c (+)= a · b` as `p` describes it, each element one chain of `f32::mul_add` over `k`
    /// in order: the values the kernels must give bit for bit.
    fn fma_matmul(c: &mut [f32], a: &[f32], b: &[f32], p: Product) {
        let Product {
            m,
            k,
            n,
            accumulate,
            ..
        } = p;
        for i in 0..m {
            for j in 0..n {
                let mut s = if accumulate { c[i * n + j] } else { 0.0 };
                for q in 0..k {
                    s = a[p.a_index(i, q)].mul_add(b[p.b_index(q, j)], s);
                }
                c[i * n + j] = s;
            }
        }
    }

    /// The panel product of `p` on `path` into a fresh buffer (or onto `c0` accumulating).
    fn on(path: Path, a: &[f32], b: &[f32], p: Product, c0: &[f32]) -> Vec<f32> {
        let mut c = c0.to_vec();
        // SAFETY: `c` holds the product's rows; the path is available (checked by the caller).
        unsafe { rows(path, c.as_mut_ptr(), a, 0, b, p, p.m) };
        c
    }

    #[test]
    fn every_vector_path_gives_the_fused_chain_s_values_bit_for_bit_in_every_layout() {
        let paths: Vec<Path> = [Path::Avx2, Path::Avx512]
            .into_iter()
            .filter(|p| p.is_available())
            .collect();
        let mut rng = stream(5, "panel");
        // full tiles and panels, every edge (rows past a tile, columns past a panel and past an
        // 8 x 8 block, k past a panel block), and the update's shapes
        for &(m, k, n) in &[
            (24, 64, 64),
            (13, 7, 17),
            (31, 300, 45),
            (7, 513, 33),
            (256, 68, 512),
            (68, 256, 512),
            (256, 256, 512),
        ] {
            let a = normal_vec(&mut rng, m * k);
            let b = normal_vec(&mut rng, k * n);
            let c0 = normal_vec(&mut rng, m * n);
            for a_t in [false, true] {
                for b_t in [false, true] {
                    for accumulate in [false, true] {
                        let p = Product::new(m, k, n)
                            .a_t(a_t)
                            .b_t(b_t)
                            .accumulate(accumulate);
                        let mut want = c0.clone();
                        fma_matmul(&mut want, &a, &b, p);
                        let mut plain = c0.clone();
                        plain_matmul(&mut plain, &a, &b, p, |x| x);
                        close(&want, &plain, 1e-5, "the fused chain against the f64 sums");
                        for &path in &paths {
                            let got = on(path, &a, &b, p, &c0);
                            assert!(
                                got.iter()
                                    .zip(&want)
                                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                                "{} {m}x{k}x{n} a_t {a_t} b_t {b_t} accumulate {accumulate}",
                                path.name()
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn only_backward_products_a_vector_wide_on_a_vector_path_are_taken() {
        let p = Product::new(256, 256, 512).b_t(true);
        assert!(!takes(Path::Baseline, &p));
        assert!(!takes(Path::Avx2, &Product::new(256, 256, 512)));
        assert!(!takes(Path::Avx2, &Product::new(256, 256, 9).a_t(true)));
        assert!(!takes(Path::Avx2, &Product::new(256, 0, 512).b_t(true)));
        for path in [Path::Avx2, Path::Avx512] {
            assert_eq!(takes(path, &p), path.is_available());
        }
    }
}
