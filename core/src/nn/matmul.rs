//! The matrix-product layer under the hand-written passes: one product `c (+)= a · b` over
//! row-major buffers ([`Product`]), run on the calling thread by the gemm crate, or by
//! `nn::panel` for the backward passes' products on a vector path ([`matmul`]), or
//! into a fresh buffer written once, on one core or with its rows split over two
//! ([`matmul_new`]), and the plain triple loop every faster product is tested against
//! ([`plain_matmul`]).
//! `nn::dense` and the bf16 tiles of `nn::amx` both build on it; it imports neither.
//!
//! Written here rather than taken whole from a crate: gemm does the multiplying; this layer is
//! only the shape, layout and accumulation of one product, checked once.

/// One matrix product `c (+)= a · b` over row-major buffers: `a` is `[m, k]` (stored `[k, m]`
/// when `a_t`), `b` is `[k, n]` (stored `[n, k]` when `b_t`), `c` is `[m, n]`; `accumulate` adds
/// to `c`'s values instead of overwriting them. [`matmul`] and the tiles' `amx::matmul` take it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Product {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a_t: bool,
    pub b_t: bool,
    pub accumulate: bool,
}

impl Product {
    /// `[m, k] x [k, n]`, both operands stored as they are, overwriting `c`.
    pub fn new(m: usize, k: usize, n: usize) -> Self {
        Self {
            m,
            k,
            n,
            a_t: false,
            b_t: false,
            accumulate: false,
        }
    }

    /// The same with `a` stored transposed (`[k, m]`) when `on`.
    pub fn a_t(self, on: bool) -> Self {
        Self { a_t: on, ..self }
    }

    /// The same with `b` stored transposed (`[n, k]`) when `on`.
    pub fn b_t(self, on: bool) -> Self {
        Self { b_t: on, ..self }
    }

    /// The same adding to `c`'s values when `on`.
    pub fn accumulate(self, on: bool) -> Self {
        Self {
            accumulate: on,
            ..self
        }
    }

    /// Where `a(i, q)` lies in `a`'s buffer, as the product stores it.
    pub fn a_index(&self, i: usize, q: usize) -> usize {
        if self.a_t {
            q * self.m + i
        } else {
            i * self.k + q
        }
    }

    /// Where `b(q, j)` lies in `b`'s buffer, as the product stores it.
    pub fn b_index(&self, q: usize, j: usize) -> usize {
        if self.b_t {
            j * self.k + q
        } else {
            q * self.n + j
        }
    }

    /// Checks the buffers against the shapes and settles a product with nothing to sum (no rows
    /// or columns, or `k == 0`); true when nothing is left to do.
    ///
    /// # Panics
    /// If a buffer's length is not its shape's, naming `who`.
    pub(crate) fn settled(&self, who: &str, c: &mut [f32], a: &[f32], b: &[f32]) -> bool {
        let Self { m, k, n, .. } = *self;
        assert!(
            a.len() == m * k && b.len() == k * n && c.len() == m * n,
            "{who}: buffers {}, {}, {} for [{m}, {k}] x [{k}, {n}]",
            a.len(),
            b.len(),
            c.len()
        );
        if k == 0 && !self.accumulate {
            c.fill(0.0);
        }
        #[cfg(test)]
        FLOPS.with(|f| f.set(f.get() + 2 * (m * k * n) as u64));
        m == 0 || n == 0 || k == 0
    }
}

#[cfg(test)]
thread_local! {
    static FLOPS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Floating-point operations (2 m k n each) of the products [`matmul`] and the tiles'
/// `amx::matmul` have run on this thread so far, counted in test builds only (an update pays
/// nothing for it): how the list of an update's products (`sac::products`) is held to what an
/// update really runs.
#[cfg(test)]
pub(crate) fn flops_on_this_thread() -> u64 {
    FLOPS.with(std::cell::Cell::get)
}

/// `c (+)= a · b` as `p` describes it, with the gemm crate on the calling thread.
///
/// # Panics
/// If a buffer's length is not its shape's (a bug in the caller).
pub fn matmul(c: &mut [f32], a: &[f32], b: &[f32], p: Product) {
    if p.settled("matmul", c, a, b) {
        return;
    }
    // SAFETY: `c` is a unique borrow holding the product's `m * n` elements (checked above).
    unsafe { rows_raw(Out(c.as_mut_ptr()), a, 0, b, p, p.m) }
}

/// `a · b` into a new `[m, n]` buffer that gemm writes once (it is not zeroed first): what a
/// pass's fresh output costs without a fill before the product. When `halves`, on two cores:
/// `c`'s rows in two halves, each half's product on its own core (`rayon::join`), for a product
/// whose caller has nothing else to run beside it (below 64 rows, or with fewer than 2 threads
/// in rayon's pool, on the calling thread). `p.accumulate` is ignored (there is nothing to add
/// to).
///
/// # Panics
/// If an operand's length is not its shape's (a bug in the caller).
pub fn matmul_new(a: &[f32], b: &[f32], p: Product, halves: bool) -> Vec<f32> {
    let p = p.accumulate(false);
    let Product { m, k, n, .. } = p;
    if k == 0 || m == 0 || n == 0 {
        let mut c = vec![0.0f32; m * n];
        matmul(&mut c, a, b, p);
        return c;
    }
    assert!(
        a.len() == m * k && b.len() == k * n,
        "matmul_new: operands {}, {} for [{m}, {k}] x [{k}, {n}]",
        a.len(),
        b.len()
    );
    #[cfg(test)]
    FLOPS.with(|f| f.set(f.get() + 2 * (m * k * n) as u64));
    let mut c: Vec<f32> = Vec::with_capacity(m * n);
    let out = Out(c.as_mut_ptr());
    // SAFETY: `out` points at `m * n` elements of spare capacity, no reference to them exists,
    // and each call below writes its own rows of them (the two halves are disjoint); gemm writes
    // every element of its rows without reading one (`accumulate` is false: gemm's `read_dst`),
    // so all `m * n` are initialised when `set_len` runs.
    unsafe {
        if halves && m >= 64 && rayon::current_num_threads() >= 2 {
            let top = m / 2;
            let (c0, c1) = (out, Out(out.0.add(top * n)));
            rayon::join(
                || rows_raw(c0, a, 0, b, Product { m: top, ..p }, m),
                || rows_raw(c1, a, top, b, Product { m: m - top, ..p }, m),
            );
        } else {
            rows_raw(out, a, 0, b, p, m);
        }
        c.set_len(m * n);
    }
    c
}

/// A product's output rows as a raw pointer, handed to the core that writes them.
#[derive(Clone, Copy)]
struct Out(*mut f32);
// SAFETY: each `Out` sent to another thread addresses rows no other thread writes or reads
// until the join that ends them (`matmul_new`).
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// Rows `first .. first + p.m` of the product whose `a` has `m_all` rows, into the `p.m * p.n`
/// elements at `c` (those rows only), with gemm on the calling thread. With `p.accumulate`
/// false gemm writes them without reading them.
///
/// # Safety
/// `c` must address `p.m * p.n` writable elements that nothing else reads or writes meanwhile
/// (initialised ones when `p.accumulate`); `a` and `b` must hold their whole shapes.
unsafe fn rows_raw(c: Out, a: &[f32], first: usize, b: &[f32], p: Product, m_all: usize) {
    let Product {
        m,
        k,
        n,
        a_t,
        b_t,
        accumulate,
    } = p;
    let path = super::simd::Path::best();
    if super::panel::takes(path, &p) {
        // SAFETY: the caller's contract is the panel product's; `takes` checked the path.
        unsafe { super::panel::rows(path, c.0, a, first, b, p, m_all) };
        return;
    }
    // (column stride, row stride) of each operand as the product reads it, and where row
    // `first` of `a` starts.
    let (a_cs, a_rs) = if a_t { (m_all, 1) } else { (1, k) };
    let (b_cs, b_rs) = if b_t { (k, 1) } else { (1, n) };
    let a_start = first * a_rs;
    debug_assert!(a_start + (m - 1) * a_rs + (k - 1) * a_cs < a.len());
    // SAFETY: from `a_start` the strides address rows `first .. first + m` of `a` only, `b`
    // whole, and `c` is this part's rows alone (the caller's contract), so it aliases neither.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.0,
            1,
            n as isize,
            accumulate,
            a.as_ptr().add(a_start),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// The plain triple loop of [`matmul`], sums in f64, each operand first passed through
/// `operand` (the identity, or a rounding such as bf16's): the reference the gemm and the tile
/// products are tested against.
pub fn plain_matmul(c: &mut [f32], a: &[f32], b: &[f32], p: Product, operand: impl Fn(f32) -> f32) {
    let Product {
        m,
        k,
        n,
        accumulate,
        ..
    } = p;
    for i in 0..m {
        for j in 0..n {
            let mut s = 0.0f64;
            for q in 0..k {
                let (av, bv) = (a[p.a_index(i, q)], b[p.b_index(q, j)]);
                s += f64::from(operand(av)) * f64::from(operand(bv));
            }
            let base = if accumulate {
                f64::from(c[i * n + j])
            } else {
                0.0
            };
            c[i * n + j] = (base + s) as f32;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rng::{normal_vec, stream};

    /// `a` equals `b` within `tol` of `b`'s largest magnitude, element by element.
    pub(crate) fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b.iter().map(|v| v.abs()).fold(0.0f32, f32::max).max(1e-3);
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * scale,
                "{what}[{i}]: {x} vs {y} (scale {scale})"
            );
        }
    }

    #[test]
    fn matmul_gives_the_plain_loop_s_products_in_every_layout() {
        let mut rng = stream(3, "matmul");
        for &(m, k, n) in &[
            (7, 5, 3),
            (256, 200, 160),
            (1, 9, 4),
            (33, 1, 17),
            (129, 3, 5),
        ] {
            let a = normal_vec(&mut rng, m * k);
            let b = normal_vec(&mut rng, k * n);
            for a_t in [false, true] {
                for b_t in [false, true] {
                    let p = Product::new(m, k, n).a_t(a_t).b_t(b_t);
                    let mut want = vec![0.0f32; m * n];
                    plain_matmul(&mut want, &a, &b, p, |x| x);
                    let mut got = vec![0.0f32; m * n];
                    matmul(&mut got, &a, &b, p);
                    close(
                        &got,
                        &want,
                        1e-5,
                        &format!("{m}x{k}x{n} a_t {a_t} b_t {b_t}"),
                    );
                    let mut acc = vec![1.0f32; m * n];
                    matmul(&mut acc, &a, &b, p.accumulate(true));
                    let plus: Vec<f32> = want.iter().map(|v| v + 1.0).collect();
                    close(&acc, &plus, 1e-5, "accumulated");
                    // into a new buffer, on one core and on two
                    for halves in [false, true] {
                        let fresh = matmul_new(&a, &b, p.accumulate(true), halves);
                        close(&fresh, &want, 1e-5, &format!("new, halves {halves}"));
                    }
                }
            }
        }
    }
}
