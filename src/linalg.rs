//! The crate's linear algebra: every solver of a linear system lives here.
//!
//! - [`cholesky`] and [`cholesky_solve`]: small dense symmetric positive
//!   definite systems (the averages' Newton step on `(d+1) x (d+1)`
//!   Hessians, the fit's per-point Hessians), the factor's diagonal stored
//!   inverted so that factoring and both substitutions cost `n` divisions.
//! - [`dense_solve`]: a general dense system by Gaussian elimination with
//!   partial pivoting (the closed interpolation's cyclic systems).
//! - [`BandedLu`]: a banded matrix LU-factored without pivoting (the
//!   interpolation's collocation matrix `A_ij = N_j(t_i)`, totally positive).
//! - [`BlockLu`]: a block banded matrix stored over its block profile and
//!   LU-factored without pivoting on fixed-size blocks (the interpolation's
//!   Newton system).
//! - [`SymBand`]: a symmetric banded matrix, Cholesky-factored, with the
//!   trace of `A^(-1) Q` by Takahashi's recurrence (the fit's normal
//!   equations and its effective degrees of freedom).
//!
//! Matrices are row-major `f64` slices. None pivots where the matrices at
//! hand do not need it (positive definite, totally positive, or the Newton
//! systems built from them); each factorisation reports a pivot that
//! vanishes instead of dividing by it.

use crate::dim::Dim;

/// Cholesky factor `L` (`a = L L^T`) of the symmetric `n x n` matrix `a`
/// (row-major; only the lower triangle is read), in place: the lower
/// triangle holds `L` below the diagonal and `1 / L_jj` on it. Returns
/// `false`, leaving `a` unspecified, when a pivot `L_jj^2` is not above
/// `min_pivot` (the matrix is not positive definite to that margin).
#[inline(always)]
pub(crate) fn cholesky(a: &mut [f64], n: usize, min_pivot: f64) -> bool {
    for j in 0..n {
        let mut diag = a[j * n + j];
        for k in 0..j {
            diag -= a[j * n + k] * a[j * n + k];
        }
        if !(diag > min_pivot) {
            return false;
        }
        let inv = 1.0 / diag.sqrt();
        a[j * n + j] = inv;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v * inv;
        }
    }
    true
}

/// Solves `L L^T x = b` in place (`x` holds `b` on entry) with the factor
/// [`cholesky`] left in `l`.
#[inline(always)]
pub(crate) fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= l[i * n + k] * x[k];
        }
        x[i] = v * l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in i + 1..n {
            v -= l[k * n + i] * x[k];
        }
        x[i] = v * l[i * n + i];
    }
}

/// Solves `A x = b` in place by Gaussian elimination with partial pivoting
/// (`a` is `size x size`, row-major, overwritten; `b` has `cols` columns,
/// row-major, and is overwritten by `x`). `false` when a pivot falls to
/// `1e-13` or below (the matrices at hand have entries of order 1) or the
/// solution is not finite.
pub(crate) fn dense_solve(a: &mut [f64], size: usize, b: &mut [f64], cols: usize) -> bool {
    for r in 0..size {
        let p = (r..size)
            .max_by(|&i, &j| a[i * size + r].abs().total_cmp(&a[j * size + r].abs()))
            .unwrap_or(r);
        if !(a[p * size + r].abs() > 1e-13) {
            return false;
        }
        if p != r {
            for c in 0..size {
                a.swap(r * size + c, p * size + c);
            }
            for c in 0..cols {
                b.swap(r * cols + c, p * cols + c);
            }
        }
        let piv = a[r * size + r];
        for i in r + 1..size {
            let f = a[i * size + r] / piv;
            if f == 0.0 {
                continue;
            }
            for c in r..size {
                a[i * size + c] -= f * a[r * size + c];
            }
            for c in 0..cols {
                b[i * cols + c] -= f * b[r * cols + c];
            }
        }
    }
    for r in (0..size).rev() {
        for c in 0..cols {
            let mut v = b[r * cols + c];
            for j in r + 1..size {
                v -= a[r * size + j] * b[j * cols + c];
            }
            b[r * cols + c] = v / a[r * size + r];
        }
    }
    b.iter().all(|x| x.is_finite())
}

/// An `n x n` matrix of bandwidth `k` (`A_ij = 0` for `|i - j| > k`) in
/// band storage, LU-factored without pivoting. Stable for the matrices it
/// is used on: a collocation matrix of B-splines is totally positive, and
/// elimination without pivoting is stable for those (de Boor, *A Practical
/// Guide to Splines*, ch. XIII).
#[derive(Debug, Clone)]
pub(crate) struct BandedLu {
    /// The order.
    pub(crate) n: usize,
    /// The bandwidth.
    pub(crate) k: usize,
    /// The factors (unit lower `L` below the diagonal, `U` on and above):
    /// row `i`, column `j` at `band[i * (2k + 1) + (j + k - i)]`.
    band: Vec<f64>,
    /// The matrix itself (before factoring), same layout.
    a: Vec<f64>,
}

impl BandedLu {
    /// Factors the matrix given in band storage (row `i`, column `j` at
    /// `band[i * (2k + 1) + (j + k - i)]`, entries outside the matrix
    /// zero). `Err(r)` when the pivot of row `r` vanishes (is `1e-300` or
    /// less in size).
    pub(crate) fn factor(n: usize, k: usize, mut band: Vec<f64>) -> Result<Self, usize> {
        let w = 2 * k + 1;
        debug_assert_eq!(band.len(), n * w);
        let a = band.clone();
        for r in 0..n {
            let piv = band[r * w + k];
            if !(piv.abs() > 1e-300) {
                return Err(r);
            }
            for i in r + 1..n.min(r + k + 1) {
                let f = band[i * w + (r + k - i)] / piv;
                band[i * w + (r + k - i)] = f;
                for j in r + 1..n.min(r + k + 1) {
                    band[i * w + (j + k - i)] -= f * band[r * w + (j + k - r)];
                }
            }
        }
        Ok(BandedLu { n, k, band, a })
    }

    /// `A_ij` of the matrix factored, zero outside the band.
    pub(crate) fn entry(&self, i: usize, j: usize) -> f64 {
        if j + self.k < i || j > i + self.k {
            0.0
        } else {
            self.a[i * (2 * self.k + 1) + (j + self.k - i)]
        }
    }

    /// Solves `A x = b` in place for `b` with `D`'s number of columns,
    /// row-major (rows of known length, so that their loops unroll).
    pub(crate) fn solve<D: Dim>(&self, d: D, b: &mut [f64]) {
        let dim = d.n();
        let (n, k, w) = (self.n, self.k, 2 * self.k + 1);
        let b = &mut b[..n * dim];
        for i in 0..n {
            let (head, tail) = b.split_at_mut(i * dim);
            let bi = &mut tail[..dim];
            let row = &self.band[i * w..][..w];
            for r in i.saturating_sub(k)..i {
                let f = row[r + k - i];
                let br = &head[r * dim..][..dim];
                for c in 0..dim {
                    bi[c] -= f * br[c];
                }
            }
        }
        for i in (0..n).rev() {
            let (head, tail) = b.split_at_mut((i + 1) * dim);
            let bi = &mut head[i * dim..][..dim];
            let row = &self.band[i * w..][..w];
            for j in i + 1..n.min(i + k + 1) {
                let f = row[j + k - i];
                let bj = &tail[(j - i - 1) * dim..][..dim];
                for c in 0..dim {
                    bi[c] -= f * bj[c];
                }
            }
            let dd = row[k];
            bi.iter_mut().for_each(|x| *x /= dd);
        }
    }
}

/// A block banded matrix of `count x count` blocks of `n x n` (`D`'s `n`),
/// stored block by block over its block profile, LU-factored in place
/// without pivoting, and its right-hand side.
///
/// The profile of block row `i` runs from its first non-zero block column
/// `lo[i]` to the last column any row up to `i` reaches (`hi[i]`); LU
/// without pivoting fills in only inside it. On these blocks the
/// elimination is the same arithmetic as scalar banded elimination, with
/// each `n x n` loop of fixed length. The buffers are kept between calls.
#[derive(Debug, Default)]
pub(crate) struct BlockLu {
    /// The profile's `n x n` blocks, row by row (the factors after
    /// [`BlockLu::factor`]).
    pub(crate) blocks: Vec<f64>,
    /// The right-hand side (the solution after [`BlockLu::solve`]).
    pub(crate) rhs: Vec<f64>,
    /// First and last stored block column of each block row.
    pub(crate) lo: Vec<usize>,
    hi: Vec<usize>,
    /// First block row reaching each block column.
    first_row: Vec<usize>,
    /// Index of each block row's first block.
    off: Vec<usize>,
    /// The last block row that column `r`'s elimination reaches.
    row_end: Vec<usize>,
    /// The factored diagonal block and one block of `L`.
    diag: Vec<f64>,
    lblk: Vec<f64>,
}

impl BlockLu {
    /// Lays out the profile of a matrix of `count` block rows whose block
    /// `(i, j)` is non-zero only where `nonzero(i, j)`, within block
    /// bandwidth `k` (`|i - j| <= k`); zeroes the blocks and the
    /// right-hand side.
    pub(crate) fn shape(
        &mut self,
        n: usize,
        count: usize,
        k: usize,
        nonzero: impl Fn(usize, usize) -> bool,
    ) {
        let nn = n * n;
        let BlockLu {
            blocks,
            rhs,
            lo,
            hi,
            first_row,
            off,
            row_end,
            diag,
            lblk,
        } = self;
        // lo[i]: the first non-zero block column of row i (or i);
        // first_row[j]: the first row reaching column j (or j); hi[i]: the
        // last column whose first row is at or before i (at least i,
        // non-decreasing in i).
        lo.clear();
        first_row.clear();
        hi.clear();
        for i in 0..count {
            let first = (i.saturating_sub(k)..=i)
                .find(|&j| nonzero(i, j))
                .unwrap_or(i);
            lo.push(first);
            let first = (i.saturating_sub(k)..=i)
                .find(|&r| nonzero(r, i))
                .unwrap_or(i);
            first_row.push(first);
        }
        for i in 0..count {
            let last = (i..(i + k + 1).min(count))
                .rev()
                .find(|&j| first_row[j] <= i)
                .unwrap_or(i);
            hi.push(last.max(hi.last().copied().unwrap_or(0)));
        }
        off.clear();
        let mut total = 0;
        for i in 0..count {
            off.push(total);
            total += hi[i] + 1 - lo[i];
        }
        // row_end[r]: the last row whose profile starts at or before r.
        row_end.clear();
        row_end.resize(count, 0);
        for (i, &l) in lo.iter().enumerate() {
            for e in &mut row_end[l..=i] {
                *e = (*e).max(i);
            }
        }
        blocks.clear();
        blocks.resize(total * nn, 0.0);
        rhs.clear();
        rhs.resize(count * n, 0.0);
        diag.resize(nn, 0.0);
        lblk.resize(nn, 0.0);
    }

    /// Zeroes the blocks and the right-hand side, keeping the profile laid
    /// out by the last [`BlockLu::shape`]: for another matrix of the same
    /// pattern (the next Newton step of one interpolation), without laying
    /// the profile out again.
    pub(crate) fn clear(&mut self) {
        self.blocks.fill(0.0);
        self.rhs.fill(0.0);
    }

    /// Where block `(i, j)` (inside the profile) starts in `blocks`, for
    /// blocks of `nn` entries.
    #[inline(always)]
    pub(crate) fn at(&self, nn: usize, i: usize, j: usize) -> usize {
        (self.off[i] + j - self.lo[i]) * nn
    }

    /// Factors the blocks in place, `A = L U` (unit lower `L`). `false`
    /// when a pivot is `1e-12` or less in size.
    pub(crate) fn factor<D: Dim>(&mut self, d: D) -> bool {
        let n = d.n();
        let nn = n * n;
        let count = self.lo.len();
        let BlockLu {
            blocks,
            lo,
            hi,
            off,
            row_end,
            diag,
            lblk,
            ..
        } = self;
        let at = |i: usize, j: usize| (off[i] + j - lo[i]) * nn;
        let diag = &mut diag[..nn];
        let lblk = &mut lblk[..nn];
        for r in 0..count {
            // A_rr = L_rr U_rr (unit lower L), in place; its copy in diag.
            let b = at(r, r);
            {
                let u = &mut blocks[b..b + nn];
                for c in 0..n {
                    let piv = u[c * n + c];
                    if !(piv.abs() > 1e-12) {
                        return false;
                    }
                    for a in c + 1..n {
                        let f = u[a * n + c] / piv;
                        u[a * n + c] = f;
                        for e in c + 1..n {
                            u[a * n + e] -= f * u[c * n + e];
                        }
                    }
                }
                diag.copy_from_slice(u);
            }
            // U_rj = L_rr^(-1) A_rj.
            for j in r + 1..=hi[r] {
                let b = at(r, j);
                let u = &mut blocks[b..b + nn];
                for c in 0..n {
                    for a in c + 1..n {
                        let f = diag[a * n + c];
                        for e in 0..n {
                            u[a * n + e] -= f * u[c * n + e];
                        }
                    }
                }
            }
            let row_r = off[r] * nn;
            for i in r + 1..=row_end[r] {
                if lo[i] > r {
                    continue;
                }
                // L_ir = A_ir U_rr^(-1), in place of A_ir and in lblk.
                let b = at(i, r);
                lblk.copy_from_slice(&blocks[b..b + nn]);
                for a in 0..n {
                    for c in 0..n {
                        let mut v = lblk[a * n + c];
                        for e in 0..c {
                            v -= lblk[a * n + e] * diag[e * n + c];
                        }
                        lblk[a * n + c] = v / diag[c * n + c];
                    }
                }
                blocks[b..b + nn].copy_from_slice(lblk);
                // A_ij -= L_ir U_rj.
                let (head, tail) = blocks.split_at_mut(off[i] * nn);
                for j in r + 1..=hi[r] {
                    let ur = row_r + (j - lo[r]) * nn;
                    let ur = &head[ur..ur + nn];
                    let t = (j - lo[i]) * nn;
                    let aij = &mut tail[t..t + nn];
                    for a in 0..n {
                        for c in 0..n {
                            let f = lblk[a * n + c];
                            for e in 0..n {
                                aij[a * n + e] -= f * ur[c * n + e];
                            }
                        }
                    }
                }
            }
        }
        true
    }

    /// Solves with the factors left by [`BlockLu::factor`] for the
    /// right-hand side in `rhs` (overwritten by the solution): forward
    /// substitution with `L`, back substitution with `U`. `false` when the
    /// solution is not finite.
    pub(crate) fn solve<D: Dim>(&mut self, d: D) -> bool {
        let n = d.n();
        let nn = n * n;
        let BlockLu {
            blocks,
            rhs,
            lo,
            hi,
            off,
            row_end,
            ..
        } = self;
        let count = lo.len();
        let at = |i: usize, j: usize| (off[i] + j - lo[i]) * nn;
        for r in 0..count {
            let (head, tail) = rhs.split_at_mut((r + 1) * n);
            let y = &mut head[r * n..];
            // y_r = L_rr^(-1) b_r.
            let b = at(r, r);
            let l = &blocks[b..b + nn];
            for c in 0..n {
                for a in c + 1..n {
                    y[a] -= l[a * n + c] * y[c];
                }
            }
            // b_i -= L_ir y_r.
            for i in r + 1..=row_end[r] {
                if lo[i] > r {
                    continue;
                }
                let b = at(i, r);
                let l = &blocks[b..b + nn];
                let bi = &mut tail[(i - r - 1) * n..(i - r) * n];
                for a in 0..n {
                    let mut v = bi[a];
                    for c in 0..n {
                        v -= l[a * n + c] * y[c];
                    }
                    bi[a] = v;
                }
            }
        }
        // Back substitution: x_r = U_rr^(-1) (y_r - sum_j U_rj x_j).
        for r in (0..count).rev() {
            let (head, tail) = rhs.split_at_mut((r + 1) * n);
            let x = &mut head[r * n..];
            for j in r + 1..=hi[r] {
                let b = at(r, j);
                let u = &blocks[b..b + nn];
                let xj = &tail[(j - r - 1) * n..(j - r) * n];
                for a in 0..n {
                    let mut v = x[a];
                    for e in 0..n {
                        v -= u[a * n + e] * xj[e];
                    }
                    x[a] = v;
                }
            }
            let b = at(r, r);
            let u = &blocks[b..b + nn];
            for a in (0..n).rev() {
                let mut v = x[a];
                for e in a + 1..n {
                    v -= u[a * n + e] * x[e];
                }
                x[a] = v / u[a * n + a];
            }
        }
        rhs.iter().all(|x| x.is_finite())
    }
}

/// A symmetric banded matrix of order `n` and half bandwidth `bw`, lower
/// band stored: row `i`, column `j` (`i - bw <= j <= i`) at
/// `v[i * (bw + 1) + j + bw - i]`.
#[derive(Debug, Clone)]
pub(crate) struct SymBand {
    pub(crate) n: usize,
    pub(crate) bw: usize,
    pub(crate) v: Vec<f64>,
}

impl SymBand {
    /// The zero matrix.
    pub(crate) fn new(n: usize, bw: usize) -> Self {
        SymBand {
            n,
            bw,
            v: vec![0.0; n * (bw + 1)],
        }
    }

    /// Sets every entry to zero.
    pub(crate) fn clear(&mut self) {
        self.v.iter_mut().for_each(|x| *x = 0.0);
    }

    #[inline(always)]
    fn idx(&self, i: usize, j: usize) -> usize {
        i * (self.bw + 1) + j + self.bw - i
    }

    /// Adds `x` at `(i, j)` with `j <= i`.
    #[inline(always)]
    pub(crate) fn add(&mut self, i: usize, j: usize, x: f64) {
        let at = self.idx(i, j);
        self.v[at] += x;
    }

    /// `self = a + b + mu * diag(a + b)`.
    pub(crate) fn combine(&mut self, a: &SymBand, b: &SymBand, mu: f64) {
        for (o, (x, y)) in self.v.iter_mut().zip(a.v.iter().zip(&b.v)) {
            *o = x + y;
        }
        if mu > 0.0 {
            for i in 0..self.n {
                let at = self.idx(i, i);
                self.v[at] *= 1.0 + mu;
            }
        }
    }

    /// In-place Cholesky factor `L` (`self = L L^T`). Fails (`false`) when a
    /// pivot is not positive or falls below `1e-13` of its diagonal entry:
    /// the matrix is singular to working precision.
    pub(crate) fn cholesky(&mut self) -> bool {
        let (n, bw) = (self.n, self.bw);
        for i in 0..n {
            let lo = i.saturating_sub(bw);
            for j in lo..=i {
                let mut s = self.v[self.idx(i, j)];
                for k in lo.max(j.saturating_sub(bw))..j {
                    s -= self.v[self.idx(i, k)] * self.v[self.idx(j, k)];
                }
                if i == j {
                    let orig = self.v[self.idx(i, i)];
                    if !(s > 1e-13 * orig) || !(orig > 0.0) {
                        return false;
                    }
                    let at = self.idx(i, i);
                    self.v[at] = s.sqrt();
                } else {
                    let at = self.idx(i, j);
                    self.v[at] = s / self.v[self.idx(j, j)];
                }
            }
        }
        true
    }

    /// Solves `L L^T x = b` in place (after [`SymBand::cholesky`]), for
    /// `cols` right-hand sides stored row-major (`b[i * cols + c]`).
    pub(crate) fn solve(&self, b: &mut [f64], cols: usize) {
        let (n, bw) = (self.n, self.bw);
        for i in 0..n {
            for k in i.saturating_sub(bw)..i {
                let l = self.v[self.idx(i, k)];
                for c in 0..cols {
                    b[i * cols + c] -= l * b[k * cols + c];
                }
            }
            let d = self.v[self.idx(i, i)];
            for c in 0..cols {
                b[i * cols + c] /= d;
            }
        }
        for i in (0..n).rev() {
            let d = self.v[self.idx(i, i)];
            for c in 0..cols {
                b[i * cols + c] /= d;
            }
            for k in i.saturating_sub(bw)..i {
                let l = self.v[self.idx(i, k)];
                for c in 0..cols {
                    b[k * cols + c] -= l * b[i * cols + c];
                }
            }
        }
    }

    /// `tr(A^(-1) q)` for the factored `A = L L^T` (this) and a symmetric `q`
    /// of the same band: the entries of `Z = A^(-1)` within the band by
    /// Takahashi's recurrence `Z_ij = (delta_ij / L_ii - sum_(k>i) L_ki Z_kj) / L_ii`
    /// (`j >= i`, from the last row up), `O(n bw^2)`.
    pub(crate) fn trace_inverse_times(&self, q: &SymBand) -> f64 {
        let (n, bw) = (self.n, self.bw);
        let mut z = SymBand::new(n, bw);
        let zget = |z: &SymBand, a: usize, b: usize| {
            let (a, b) = if a >= b { (a, b) } else { (b, a) };
            z.v[z.idx(a, b)]
        };
        let mut trace = 0.0;
        for i in (0..n).rev() {
            let top = (i + bw).min(n - 1);
            let lii = self.v[self.idx(i, i)];
            for j in (i..=top).rev() {
                let mut s = if i == j { 1.0 / lii } else { 0.0 };
                for k in i + 1..=top {
                    s -= self.v[self.idx(k, i)] * zget(&z, k, j);
                }
                let at = z.idx(j, i);
                z.v[at] = s / lii;
            }
            for j in i..=top {
                let f = if j == i { 1.0 } else { 2.0 };
                trace += f * z.v[z.idx(j, i)] * q.v[q.idx(j, i)];
            }
        }
        trace
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // dense reference matrices, indexed as in the maths
mod tests {
    use super::*;
    use crate::dim::{dispatch_dim, Const};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn rng(seed: u64) -> rand::rngs::StdRng {
        rand::rngs::StdRng::seed_from_u64(seed)
    }

    /// `A x` for a dense row-major `A` (`rows x cols`) and `x` with
    /// `rhs_cols` columns.
    fn mul(a: &[f64], rows: usize, cols: usize, x: &[f64], rhs_cols: usize) -> Vec<f64> {
        let mut out = vec![0.0; rows * rhs_cols];
        for i in 0..rows {
            for c in 0..rhs_cols {
                out[i * rhs_cols + c] = (0..cols)
                    .map(|j| a[i * cols + j] * x[j * rhs_cols + c])
                    .sum();
            }
        }
        out
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    }

    /// A dense symmetric positive definite matrix, `M M^T + n I`.
    fn spd_dense(n: usize, g: &mut impl Rng) -> Vec<f64> {
        let m: Vec<f64> = (0..n * n).map(|_| g.random_range(-1.0..1.0)).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| m[i * n + k] * m[j * n + k]).sum::<f64>()
                    + if i == j { n as f64 } else { 0.0 };
            }
        }
        a
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(100))]

        /// `L L^T x = b` solved, multiplied back by the matrix itself.
        #[test]
        fn cholesky_solves_spd_systems(seed in any::<u64>(), n in 1usize..=8) {
            let mut g = rng(seed);
            let a = spd_dense(n, &mut g);
            let b: Vec<f64> = (0..n).map(|_| g.random_range(-1.0..1.0)).collect();
            let mut l = a.clone();
            prop_assert!(cholesky(&mut l, n, 0.0));
            let mut x = b.clone();
            cholesky_solve(&l, n, &mut x);
            let back = mul(&a, n, n, &x, 1);
            prop_assert!(max_diff(&back, &b) < 1e-13 * n as f64, "{back:?} vs {b:?}");
        }

        /// A random well-conditioned general system (diagonally dominant
        /// after a random row permutation, so that pivoting is exercised),
        /// several right-hand sides, multiplied back.
        #[test]
        fn dense_solve_solves_general_systems(seed in any::<u64>(), n in 1usize..=12, cols in 1usize..=4) {
            let mut g = rng(seed);
            let mut a: Vec<f64> = (0..n * n).map(|_| g.random_range(-1.0..1.0)).collect();
            for i in 0..n {
                a[i * n + i] += 2.0 * n as f64 * if g.random_bool(0.5) { 1.0 } else { -1.0 };
            }
            for i in (1..n).rev() {
                let j = g.random_range(0..=i);
                for c in 0..n {
                    a.swap(i * n + c, j * n + c);
                }
            }
            let b: Vec<f64> = (0..n * cols).map(|_| g.random_range(-1.0..1.0)).collect();
            let (mut f, mut x) = (a.clone(), b.clone());
            prop_assert!(dense_solve(&mut f, n, &mut x, cols));
            let back = mul(&a, n, n, &x, cols);
            prop_assert!(max_diff(&back, &b) < 1e-13, "{back:?} vs {b:?}");
        }

        /// A banded, diagonally dominant system of `D`'s columns, against
        /// the dense matrix it stands for.
        #[test]
        fn banded_lu_solves_banded_systems(seed in any::<u64>(), n in 1usize..=20, k in 0usize..=4, dim in 2usize..=5) {
            let mut g = rng(seed);
            let w = 2 * k + 1;
            let mut band = vec![0.0; n * w];
            let mut dense = vec![0.0; n * n];
            for i in 0..n {
                for j in i.saturating_sub(k)..(i + k + 1).min(n) {
                    let v = if i == j { 2.0 * w as f64 } else { g.random_range(-1.0..1.0) };
                    band[i * w + (j + k - i)] = v;
                    dense[i * n + j] = v;
                }
            }
            let lu = BandedLu::factor(n, k, band).expect("dominant diagonal");
            for i in 0..n {
                for j in 0..n {
                    prop_assert_eq!(lu.entry(i, j), dense[i * n + j]);
                }
            }
            let b: Vec<f64> = (0..n * dim).map(|_| g.random_range(-1.0..1.0)).collect();
            let mut x = b.clone();
            dispatch_dim!(dim, |d| lu.solve(d, &mut x));
            let back = mul(&dense, n, n, &x, dim);
            prop_assert!(max_diff(&back, &b) < 1e-13, "{back:?} vs {b:?}");
        }

        /// A block banded system over a random profile (rows starting at
        /// random columns within the bandwidth), against the dense matrix.
        #[test]
        fn block_lu_solves_block_banded_systems(seed in any::<u64>(), count in 1usize..=10, k in 0usize..=3) {
            let d = Const::<3>;
            let n = 3;
            let mut g = rng(seed);
            // Block (i, j) non-zero for first[i] <= j <= i + k, and the
            // transposed pattern below the diagonal kept as it falls.
            let first: Vec<usize> = (0..count).map(|i| g.random_range(i.saturating_sub(k)..=i)).collect();
            let nonzero = |i: usize, j: usize| j + k >= i && j <= i + k && j >= first[i];
            let size = count * n;
            let mut dense = vec![0.0; size * size];
            let mut lu = BlockLu::default();
            lu.shape(n, count, k, nonzero);
            for i in 0..count {
                for j in 0..count {
                    if !nonzero(i, j) {
                        continue;
                    }
                    let at = lu.at(n * n, i, j);
                    for a in 0..n {
                        for c in 0..n {
                            let v = if i == j && a == c {
                                4.0 * (k + 1) as f64 * n as f64
                            } else {
                                g.random_range(-1.0..1.0)
                            };
                            lu.blocks[at + a * n + c] = v;
                            dense[(i * n + a) * size + j * n + c] = v;
                        }
                    }
                }
            }
            let b: Vec<f64> = (0..size).map(|_| g.random_range(-1.0..1.0)).collect();
            lu.rhs.copy_from_slice(&b);
            prop_assert!(lu.factor(d));
            prop_assert!(lu.solve(d));
            let back = mul(&dense, size, size, &lu.rhs, 1);
            prop_assert!(max_diff(&back, &b) < 1e-13, "{back:?} vs {b:?}");
        }
    }

    #[test]
    fn factorisations_report_vanishing_pivots() {
        let mut a = vec![1.0, 1.0, 1.0, 1.0];
        assert!(!cholesky(&mut a.clone(), 2, 0.0));
        assert!(!dense_solve(&mut a, 2, &mut [1.0, 2.0], 1));
        // [[1, 1], [1, 1]] in band storage (k = 1): row 1's pivot vanishes.
        assert_eq!(
            BandedLu::factor(2, 1, vec![0.0, 1.0, 1.0, 1.0, 1.0, 0.0]).err(),
            Some(1)
        );
        let mut lu = BlockLu::default();
        lu.shape(2, 1, 0, |_, _| true);
        assert!(!lu.factor(Const::<2>));
    }

    fn band_from_dense(a: &[Vec<f64>], bw: usize) -> SymBand {
        let mut b = SymBand::new(a.len(), bw);
        for i in 0..a.len() {
            for j in i.saturating_sub(bw)..=i {
                b.add(i, j, a[i][j]);
            }
        }
        b
    }

    /// A banded SPD matrix: a random band plus a dominant diagonal.
    fn spd(n: usize, bw: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = rng(seed);
        let mut a = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in i.saturating_sub(bw)..i {
                let v: f64 = rng.random_range(-1.0..1.0);
                a[i][j] = v;
                a[j][i] = v;
            }
            a[i][i] = 2.0 * bw as f64 + 1.0;
        }
        a
    }

    #[test]
    fn band_cholesky_solves_and_traces_like_dense_inverse() {
        let (n, bw) = (13, 3);
        let a = spd(n, bw, 1);
        let q = spd(n, bw, 2);
        let mut f = band_from_dense(&a, bw);
        let qb = band_from_dense(&q, bw);
        assert!(f.cholesky());
        // Dense inverse by Gauss-Jordan, independent of the band code.
        let mut m: Vec<Vec<f64>> = a
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut r = r.clone();
                r.extend((0..n).map(|j| if i == j { 1.0 } else { 0.0 }));
                r
            })
            .collect();
        for c in 0..n {
            let p = m[c][c];
            let row = m[c].clone();
            for (r, rowr) in m.iter_mut().enumerate() {
                let fct = if r == c { 1.0 - 1.0 / p } else { rowr[c] / p };
                for k in 0..2 * n {
                    rowr[k] -= fct * row[k];
                }
            }
        }
        let inv: Vec<Vec<f64>> = m.iter().map(|r| r[n..].to_vec()).collect();
        let mut want = 0.0;
        for i in 0..n {
            for j in 0..n {
                want += inv[i][j] * q[j][i];
            }
        }
        let got = f.trace_inverse_times(&qb);
        assert!((got - want).abs() < 1e-12 * want.abs(), "{got} vs {want}");
        let mut b: Vec<f64> = (0..n).map(|i| i as f64 - 3.0).collect();
        let x: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| inv[i][j] * b[j]).sum())
            .collect();
        f.solve(&mut b, 1);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-13, "{i}: {} vs {}", b[i], x[i]);
        }
    }
}
