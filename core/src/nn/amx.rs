//! Matrix products in bf16 on Intel AMX tiles, f32 in and out: the `sac.precision: bf16` path of
//! [`dense`](super::dense)'s products.
//!
//! Each operand is rounded to bf16 (round to nearest even) while it is packed into the tiles'
//! layouts; the tiles' dot products (`TDPBF16PS`) accumulate in f32. On this project's Xeon
//! (Sapphire Rapids) a `[256, 512] x [512, 256]` product takes a fraction of the f32 gemm's time
//! (docs/PERFORMANCE.md); the price is bf16's 8-bit mantissa in the operands.
//!
//! Why by hand: neither the gemm crate (f32, f16) nor burn's backends reach AMX, Rust's AMX
//! intrinsics are nightly-only, and the crates that have AMX kernels wrap them in their own
//! inference frameworks (tract's packed-matrix types). The kernel here is one 32 x 32 block of
//! four accumulator tiles, written in `asm!`, over operands packed once per product; it is
//! tested against [`reference`], a plain loop over the same bf16-rounded operands.
//!
//! [`available`] asks the CPU (CPUID: AMX-TILE, AMX-BF16) and the kernel (`arch_prctl`
//! permission for the tile data) once per process; without both, [`matmul`] is never called.

pub use super::matmul::Product;

/// Whether this process may run AMX bf16 tile products (CPU support and the kernel's
/// permission), asked once.
pub fn available() -> bool {
    static GATE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *GATE.get_or_init(imp::probe)
}

/// Whether a product of these dimensions is worth the tiles: each dimension at least one tile
/// (16); smaller ones (a critic's one output, a first layer's few inputs) stay f32, where
/// padding to a tile would cost more than it saves.
pub fn worth(m: usize, k: usize, n: usize) -> bool {
    m >= 16 && k >= 16 && n >= 16
}

/// Rounds `x` to the nearest bf16 (ties to even), as its upper 16 bits, as AVX-512 BF16's
/// `VCVTNE2PS2BF16` does: NaN stays NaN and a subnormal becomes a zero of its sign.
pub fn to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) as u16) | 0x0040;
    }
    if x.is_subnormal() {
        return ((bits >> 16) as u16) & 0x8000;
    }
    let lsb = (bits >> 16) & 1;
    (bits.wrapping_add(0x7FFF + lsb) >> 16) as u16
}

/// The f32 value of a bf16.
pub fn from_bf16(h: u16) -> f32 {
    f32::from_bits(u32::from(h) << 16)
}

/// `c (+)= a · b` as `p` describes it, the operands rounded to bf16 and the sums kept in f32.
///
/// # Panics
/// If a buffer's length is not its shape's, or if [`available`] is false.
pub fn matmul(c: &mut [f32], a: &[f32], b: &[f32], p: Product) {
    assert!(available(), "amx matmul called without AMX");
    if p.settled("amx matmul", c, a, b) {
        return;
    }
    imp::matmul(c, a, b, p);
}

/// The plain reference of [`matmul`]: the same bf16-rounded operands, products summed in f64.
pub fn reference(c: &mut [f32], a: &[f32], b: &[f32], p: Product) {
    super::matmul::plain_matmul(c, a, b, p, |x| from_bf16(to_bf16(x)));
}

#[cfg(target_arch = "x86_64")]
mod imp {
    use super::{Product, to_bf16};
    use std::arch::asm;
    use std::arch::x86_64::*;
    use std::cell::RefCell;

    /// Rows of a tile, and its f32 columns (64 bytes a row).
    const T: usize = 16;
    /// bf16 values along k in one tile row.
    const TK: usize = 32;
    /// The kernel's block: 2 x 2 accumulator tiles.
    const BLOCK: usize = 2 * T;

    /// The tile configuration `ldtilecfg` reads (palette 1): rows and bytes per row of each tile.
    #[repr(C, align(64))]
    struct TileConfig {
        palette: u8,
        start_row: u8,
        reserved: [u8; 14],
        colsb: [u16; 16],
        rows: [u8; 16],
    }

    pub(super) fn probe() -> bool {
        // CPUID leaf 7, sub-leaf 0: EDX bit 22 AMX-BF16, bit 24 AMX-TILE.
        // SAFETY: CPUID leaf 7 exists on every x86-64 CPU this runs on (leaf 0 says how many
        // leaves there are; we check it first).
        let max_leaf = std::arch::x86_64::__cpuid(0).eax;
        if max_leaf < 7 {
            return false;
        }
        let edx = std::arch::x86_64::__cpuid_count(7, 0).edx;
        if edx & (1 << 22) == 0 || edx & (1 << 24) == 0 {
            return false;
        }
        // The packers convert with AVX-512 BF16, which every AMX CPU has; checked all the same.
        if !(is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512bf16"))
        {
            return false;
        }
        // Linux hands out the tile data's register state only on request (ARCH_REQ_XCOMP_PERM
        // for XFEATURE_XTILEDATA), for the whole process.
        const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
        const XFEATURE_XTILEDATA: libc::c_long = 18;
        // SAFETY: arch_prctl with these arguments only changes this process's permission.
        unsafe {
            libc::syscall(
                libc::SYS_arch_prctl,
                ARCH_REQ_XCOMP_PERM,
                XFEATURE_XTILEDATA,
            ) == 0
        }
    }

    /// The packed operands of one product, kept per thread so a product allocates nothing.
    #[derive(Default)]
    struct Scratch {
        /// `a` as `[mp, kp]` bf16 rows.
        a: Vec<u16>,
        /// `b` as `np / 16` panels of `[kp / 2, 16]` bf16 pairs (VNNI).
        b: Vec<u32>,
        /// One block of `c` where it does not fill whole tiles.
        edge: Vec<f32>,
    }

    thread_local! {
        static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
    }

    fn pair(lo: f32, hi: f32) -> u32 {
        u32::from(to_bf16(lo)) | (u32::from(to_bf16(hi)) << 16)
    }

    /// `out` at `len` elements, zeroed unless the packer overwrites every one (`full`: no
    /// padding), which spares a pass over the buffer.
    fn resize_padded<V: Copy + Default>(out: &mut Vec<V>, len: usize, full: bool) {
        if full {
            out.resize(len, V::default());
        } else {
            out.clear();
            out.resize(len, V::default());
        }
    }

    /// 32 floats from `src` as 32 bf16 in order (round to nearest even).
    ///
    /// # Safety
    /// AVX-512 BF16 must be there (every AMX CPU has it; `probe` checks) and `src` readable for
    /// 32 floats.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn bf16x32(src: *const f32) -> __m512i {
        // SAFETY: the caller's contract.
        unsafe {
            let lo = _mm512_loadu_ps(src);
            let hi = _mm512_loadu_ps(src.add(T));
            std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo))
        }
    }

    /// 16 pairs `bf16(lo[j]) | bf16(hi[j]) << 16`.
    ///
    /// # Safety
    /// As [`bf16x32`], `lo` and `hi` readable for 16 floats.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pairs16(lo: *const f32, hi: *const f32) -> __m512i {
        // SAFETY: the caller's contract.
        unsafe {
            let v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(hi), _mm512_loadu_ps(lo));
            // [lo 0..16, hi 0..16] -> lo0 hi0 lo1 hi1 ...
            let interleave = _mm512_set_epi16(
                31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5,
                20, 4, 19, 3, 18, 2, 17, 1, 16, 0,
            );
            _mm512_permutexvar_epi16(interleave, std::mem::transmute::<__m512bh, __m512i>(v))
        }
    }

    /// `[0, stride, 2 stride, ...]`, the offsets of a 16-lane scatter.
    #[target_feature(enable = "avx512f")]
    fn lanes(stride: usize) -> __m512i {
        let s = stride as i32;
        _mm512_mullo_epi32(
            _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0),
            _mm512_set1_epi32(s),
        )
    }

    /// Packs `a` (`[m, k]`, stored `[k, m]` when `a_t`) into `[mp, kp]` bf16 rows, zero-padded.
    ///
    /// # Safety
    /// AVX-512 BF16 must be there (`probe`); compiled with it so that the intrinsics inline.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pack_a(
        out: &mut Vec<u16>,
        a: &[f32],
        a_t: bool,
        m: usize,
        k: usize,
        mp: usize,
        kp: usize,
    ) {
        resize_padded(out, mp * kp, mp == m && kp == k);
        if a_t {
            // Storage row p is column p of `a`. Two storage rows give 16 rows' pairs of
            // columns (2q, 2q + 1), scattered to those rows' q-th pair.
            let whole_rows = m / T * T;
            let out32 = out.as_mut_ptr().cast::<i32>();
            // SAFETY: probe checked AVX-512 BF16; reads are inside `a` (rows 2q + 1 < k,
            // columns i0 + 16 <= m); each scattered lane lands in row i0 + lane's pair q,
            // inside `out` (mp x kp bf16 = mp x kp / 2 pairs).
            unsafe {
                let offsets = lanes(kp / 2);
                for i0 in (0..whole_rows).step_by(T) {
                    for q in 0..k / 2 {
                        let v = pairs16(
                            a.as_ptr().add(2 * q * m + i0),
                            a.as_ptr().add((2 * q + 1) * m + i0),
                        );
                        _mm512_i32scatter_epi32::<4>(out32.add(i0 * kp / 2 + q), offsets, v);
                    }
                }
            }
            for p in 0..k {
                let first = if p < k / 2 * 2 { whole_rows } else { 0 };
                for i in first..m {
                    out[i * kp + p] = to_bf16(a[p * m + i]);
                }
            }
        } else {
            let whole = k / TK * TK;
            for (i, src) in a.chunks_exact(k).enumerate() {
                let dst = &mut out[i * kp..(i + 1) * kp];
                for p0 in (0..whole).step_by(TK) {
                    // SAFETY: probe checked AVX-512 BF16; 32 floats from p0 < whole <= k are
                    // inside the row, and 32 bf16 from p0 inside the packed row (kp >= whole).
                    unsafe {
                        _mm512_storeu_si512(
                            dst.as_mut_ptr().add(p0).cast(),
                            bf16x32(src.as_ptr().add(p0)),
                        );
                    }
                }
                for p in whole..k {
                    dst[p] = to_bf16(src[p]);
                }
            }
        }
    }

    /// Packs `b` (`[k, n]`, stored `[n, k]` when `b_t`) into panels of 16 columns, each
    /// `[kp / 2, 16]` pairs `(b[2r][j], b[2r + 1][j])`, zero-padded.
    ///
    /// # Safety
    /// As [`pack_a`].
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    unsafe fn pack_b(
        out: &mut Vec<u32>,
        b: &[f32],
        b_t: bool,
        k: usize,
        n: usize,
        kp: usize,
        np: usize,
    ) {
        resize_padded(out, np * kp / 2, np == n && kp == k);
        let panel = kp / 2 * T;
        let whole_pairs = k / 2;
        if b_t {
            // Storage row j is column j of `b`: 32 of its floats are 16 pairs in order, which
            // go 16 pairs apart in column j's panel.
            let whole = k / TK * TK;
            let ptr = out.as_mut_ptr().cast::<i32>();
            for j in 0..n {
                let base = (j / T) * panel + j % T;
                let col = &b[j * k..(j + 1) * k];
                // SAFETY: probe checked AVX-512 BF16; 32 floats from p0 < whole <= k are inside
                // the column, and lane t lands at pair (p0 / 2 + t) of column j, inside `out`.
                unsafe {
                    let offsets = lanes(T);
                    for p0 in (0..whole).step_by(TK) {
                        let v = bf16x32(col.as_ptr().add(p0));
                        _mm512_i32scatter_epi32::<4>(ptr.add(base + p0 / 2 * T), offsets, v);
                    }
                }
                for r in whole / 2..k.div_ceil(2) {
                    let hi = if 2 * r + 1 < k { col[2 * r + 1] } else { 0.0 };
                    out[base + r * T] = pair(col[2 * r], hi);
                }
            }
        } else {
            let whole_cols = n / T * T;
            for r in 0..k.div_ceil(2) {
                let lo = &b[2 * r * n..][..n];
                let hi = (2 * r + 1 < k).then(|| &b[(2 * r + 1) * n..][..n]);
                if let (Some(hi), true) = (hi, r < whole_pairs) {
                    for j0 in (0..whole_cols).step_by(T) {
                        // SAFETY: probe checked AVX-512 BF16; 16 floats from j0 + 16 <= n in
                        // both rows, 16 pairs into the panel's row r.
                        unsafe {
                            let v = pairs16(lo.as_ptr().add(j0), hi.as_ptr().add(j0));
                            _mm512_storeu_si512(
                                out.as_mut_ptr().add((j0 / T) * panel + r * T).cast(),
                                v,
                            );
                        }
                    }
                }
                let first = if hi.is_some() { whole_cols } else { 0 };
                for j in first..n {
                    out[(j / T) * panel + r * T + j % T] = pair(lo[j], hi.map_or(0.0, |h| h[j]));
                }
            }
        }
    }

    pub(super) fn matmul(c: &mut [f32], a: &[f32], b: &[f32], p: Product) {
        let Product {
            m,
            k,
            n,
            a_t,
            b_t,
            accumulate,
        } = p;
        let mp = m.div_ceil(BLOCK) * BLOCK;
        let np = n.div_ceil(BLOCK) * BLOCK;
        let kp = k.div_ceil(TK) * TK;
        SCRATCH.with(|s| {
            let s = &mut *s.borrow_mut();
            // SAFETY: `probe` (asserted through `available` by the caller) found AVX-512 BF16.
            unsafe {
                pack_a(&mut s.a, a, a_t, m, k, mp, kp);
                pack_b(&mut s.b, b, b_t, k, n, kp, np);
            }
            s.edge.resize(BLOCK * BLOCK, 0.0);
            // SAFETY: `probe` succeeded (the caller asserted `available`); every tile access
            // below stays inside the packed buffers (sized mp x kp, np x kp / 2), inside `c`
            // for whole blocks, or inside `edge` for partial ones.
            unsafe { blocks(c, &s.a, &s.b, &mut s.edge, (m, n), (mp, kp, np), accumulate) };
        });
    }

    /// All 32 x 32 blocks of `c` from the packed operands.
    ///
    /// # Safety
    /// AMX must be available and permitted; the buffers must have the packed sizes.
    unsafe fn blocks(
        c: &mut [f32],
        pa: &[u16],
        pb: &[u32],
        edge: &mut [f32],
        (m, n): (usize, usize),
        (mp, kp, np): (usize, usize, usize),
        accumulate: bool,
    ) {
        let mut cfg = TileConfig {
            palette: 1,
            start_row: 0,
            reserved: [0; 14],
            colsb: [0; 16],
            rows: [0; 16],
        };
        for t in 0..8 {
            cfg.rows[t] = T as u8;
            cfg.colsb[t] = 64;
        }
        let panel = kp / 2 * T;
        let a_stride = (kp * 2) as isize;
        let b_stride: isize = 64;
        // SAFETY (all asm below): tiles 0-3 accumulate, 4-5 hold a's rows, 6-7 b's panels, as
        // configured; the addresses are inside the buffers (see the caller).
        unsafe {
            asm!("ldtilecfg [{}]", in(reg) &raw const cfg, options(nostack));
            for j0 in (0..np).step_by(BLOCK) {
                for i0 in (0..mp).step_by(BLOCK) {
                    let whole = i0 + BLOCK <= m && j0 + BLOCK <= n;
                    // Where the block's accumulators come from and go to.
                    let (out, stride): (*mut f32, usize) = if whole {
                        (c.as_mut_ptr().add(i0 * n + j0), n)
                    } else {
                        edge.fill(0.0);
                        if accumulate {
                            for r in 0..BLOCK.min(m - i0) {
                                let cols = BLOCK.min(n - j0);
                                edge[r * BLOCK..r * BLOCK + cols]
                                    .copy_from_slice(&c[(i0 + r) * n + j0..][..cols]);
                            }
                        }
                        (edge.as_mut_ptr(), BLOCK)
                    };
                    let cs = (stride * 4) as isize;
                    let c00 = out;
                    let c01 = out.add(T);
                    let c10 = out.add(T * stride);
                    let c11 = out.add(T * stride + T);
                    if accumulate || !whole {
                        asm!(
                            "tileloadd tmm0, [{c00} + {cs}*1]",
                            "tileloadd tmm1, [{c01} + {cs}*1]",
                            "tileloadd tmm2, [{c10} + {cs}*1]",
                            "tileloadd tmm3, [{c11} + {cs}*1]",
                            c00 = in(reg) c00, c01 = in(reg) c01, c10 = in(reg) c10,
                            c11 = in(reg) c11, cs = in(reg) cs, options(nostack),
                        );
                    } else {
                        asm!(
                            "tilezero tmm0",
                            "tilezero tmm1",
                            "tilezero tmm2",
                            "tilezero tmm3",
                            options(nostack, nomem)
                        );
                    }
                    let a0 = pa.as_ptr().add(i0 * kp);
                    let a1 = pa.as_ptr().add((i0 + T) * kp);
                    let b0 = pb.as_ptr().add((j0 / T) * panel);
                    let b1 = pb.as_ptr().add((j0 / T + 1) * panel);
                    for p0 in (0..kp).step_by(TK) {
                        asm!(
                            // Tiles are not renamed: each load waits for the products
                            // still reading its tile, so loads sit between products.
                            "tileloadd tmm4, [{a0} + {sa}*1]",
                            "tileloadd tmm6, [{b0} + {sb}*1]",
                            "tdpbf16ps tmm0, tmm4, tmm6",
                            "tileloadd tmm7, [{b1} + {sb}*1]",
                            "tdpbf16ps tmm1, tmm4, tmm7",
                            "tileloadd tmm5, [{a1} + {sa}*1]",
                            "tdpbf16ps tmm2, tmm5, tmm6",
                            "tdpbf16ps tmm3, tmm5, tmm7",
                            a0 = in(reg) a0.add(p0), a1 = in(reg) a1.add(p0),
                            b0 = in(reg) b0.add(p0 / 2 * T), b1 = in(reg) b1.add(p0 / 2 * T),
                            sa = in(reg) a_stride, sb = in(reg) b_stride, options(nostack),
                        );
                    }
                    asm!(
                        "tilestored [{c00} + {cs}*1], tmm0",
                        "tilestored [{c01} + {cs}*1], tmm1",
                        "tilestored [{c10} + {cs}*1], tmm2",
                        "tilestored [{c11} + {cs}*1], tmm3",
                        c00 = in(reg) c00, c01 = in(reg) c01, c10 = in(reg) c10,
                        c11 = in(reg) c11, cs = in(reg) cs, options(nostack),
                    );
                    if !whole {
                        for r in 0..BLOCK.min(m - i0) {
                            let cols = BLOCK.min(n - j0);
                            c[(i0 + r) * n + j0..][..cols]
                                .copy_from_slice(&edge[r * BLOCK..r * BLOCK + cols]);
                        }
                    }
                }
            }
            asm!("tilerelease", options(nostack, nomem));
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    pub(super) fn probe() -> bool {
        false
    }

    pub(super) fn matmul(_: &mut [f32], _: &[f32], _: &[f32], _: super::Product) {
        unreachable!("amx::matmul without AMX (available() is false here)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random(len: usize, rng: &mut impl Rng) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    #[test]
    fn bf16_rounding_is_to_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3F80);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties to the even one, 1.
        assert_eq!(to_bf16(1.0 + 2f32.powi(-8)), 0x3F80);
        // 1 + 3 * 2^-8 is halfway between 1 + 2^-7 and 1 + 2^-6: ties to 1 + 2^-6 (even).
        assert_eq!(to_bf16(1.0 + 3.0 * 2f32.powi(-8)), 0x3F82);
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        // Subnormals flush to a zero of their sign, as the hardware conversion does.
        assert_eq!(to_bf16(-1e-40), 0x8000);
        assert_eq!(to_bf16(1e-40), 0x0000);
    }

    #[test]
    fn tile_products_match_the_plain_loop_in_every_layout_and_shape() {
        if !available() {
            eprintln!("skipped: this CPU or kernel offers no AMX bf16 tiles");
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        // Whole blocks, partial blocks, odd k, k under one tile row, the SAC update's shapes.
        for &(m, k, n) in &[
            (32, 32, 32),
            (256, 512, 256),
            (17, 33, 45),
            (48, 7, 80),
            (256, 6, 512),
            (512, 256, 256),
            (1, 1, 1),
        ] {
            for (a_t, b_t) in [(false, false), (true, false), (false, true), (true, true)] {
                for accumulate in [false, true] {
                    let a = random(m * k, &mut rng);
                    let b = random(k * n, &mut rng);
                    let start = random(m * n, &mut rng);
                    let mut want = start.clone();
                    let p = Product::new(m, k, n)
                        .a_t(a_t)
                        .b_t(b_t)
                        .accumulate(accumulate);
                    reference(&mut want, &a, &b, p);
                    let mut got = start.clone();
                    matmul(&mut got, &a, &b, p);
                    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                        // f32 sums in another order than the reference's f64 sum.
                        let tol = 1e-5 * (k as f32).sqrt() * 4.0 + 1e-5 * w.abs();
                        assert!(
                            (g - w).abs() <= tol,
                            "[{m},{k}]x[{k},{n}] a_t {a_t} b_t {b_t} acc {accumulate}: \
                             element {i} {g} against {w}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn tile_products_are_close_to_f32_products() {
        if !available() {
            eprintln!("skipped: this CPU or kernel offers no AMX bf16 tiles");
            return;
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let (m, k, n) = (64, 256, 64);
        let a = random(m * k, &mut rng);
        let b = random(k * n, &mut rng);
        let mut exact = vec![0.0; m * n];
        super::super::matmul::matmul(&mut exact, &a, &b, Product::new(m, k, n));
        let mut tiles = vec![0.0; m * n];
        matmul(&mut tiles, &a, &b, Product::new(m, k, n));
        // Each operand's relative rounding is at most 2^-9; sums of k random-sign products of
        // magnitude ~1/3 keep the error near 2^-8 * sqrt(k) / 3.
        let worst = exact
            .iter()
            .zip(&tiles)
            .map(|(e, t)| (e - t).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 0.05, "bf16 products {worst} away from f32");
        assert!(worst > 0.0, "the products were not rounded to bf16");
    }
}
