//! The Newton step of the open interpolation: the exact Jacobian of the
//! averages, block banded, assembled over its profile and solved by block
//! LU ([`crate::linalg::BlockLu`]); chord steps with a kept factor, and
//! Newton's method on the interpolation conditions themselves
//! (`direct_newton`).

use crate::average::{factor_apply, AngleCarry};
use crate::dim::Dim;
use crate::linalg::{BandedLu, BlockLu};
use crate::sphere::{atan2_nonneg, dot, exp_step_all, log_derivative_add, norm, Angle};

/// Replaces the residuals `e_i = l_(s_i)(c_i)` in `resid` by the Newton
/// step for the control points. Linearising `s_i = avg(p, N(t_i))` by the
/// implicit function theorem, `ds_i = H_i^(-1) sum_j N_j(t_i) D_ij dp_j`, where
/// `H_i` is the Hessian of the averaged squared distance at `s_i` and `D_ij`
/// the derivative of `l_(s_i)(p)` with respect to `p` at `p_j`: `1` along the
/// geodesic from `s_i` (carrying `p_j`'s outward direction to `s_i`'s) and
/// `theta / sin(theta)` across it. Near the solution `d l_s(c_i) / ds = -I`,
/// so the step solves
///
/// ```text
/// sum_j N_j(t_i) D_ij x_j + s_i (p_i . x_i) = H_i e_i      (i = 0..n)
/// ```
///
/// in ambient coordinates; the `s_i (p_i . x_i)` term, normal to the rest of
/// row `i`, makes `x_i` tangent at `p_i`. The matrix is block banded (blocks
/// of `d + 1`, block bandwidth `k`), stored block by block over its block
/// profile (block row `i` from its first non-zero block column to the last
/// column any earlier row reaches; LU without pivoting fills in only inside
/// it), and solved by block LU without pivoting: the same arithmetic as
/// scalar banded elimination (`newton_step_band`, kept as the tests'
/// reference), on fixed-size `n x n` blocks. For points at the knots of
/// uniform knots the profile is block tridiagonal in the interior.
/// Returns `false` (leaving `resid` as it was) when a pivot vanishes or
/// `H_i` is not positive definite; the caller then takes the collocation
/// step.
///
/// With `rows`, row `i` is linearised where the sample solve for `s_i` last
/// evaluated, `q_i` (its start, or its last iterate before the step it
/// returned: within that step of `s_i`), with the angles and the factored
/// Hessian the solve left there (see [`linearised_row`]): the Jacobian at
/// points `O(|q_i - s_i|)` from the exact ones, which keeps Newton's
/// quadratic rate (that distance is at most the last miss, and below `3e-8`
/// rad where the solve stopped on its quadratic bound). Rows without them
/// (a one-point average, a solve that did not factor its Hessian) evaluate
/// the Hessian at `s_i` as before.
pub(super) fn newton_step<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut BlockWork,
    lin: Linearise,
) -> bool {
    let n = d.n();
    let nn = n * n;
    let count = lu.n;
    let k = lu.k;
    let BlockWork {
        system,
        pts,
        ws,
        angles,
        largest_rhs,
        laid_out,
    } = work;
    *largest_rhs = 0.0;
    // The profile depends on `lu`'s pattern alone, the same at every step
    // of one interpolation: laid out at its first step, zeroed at the others
    // (laying it out again cost 3% of a 12-point interpolation).
    if *laid_out {
        system.clear();
    } else {
        system.shape(n, count, k, |i, j| lu.entry(i, j) != 0.0);
        *laid_out = true;
    }
    angles.resize(2 * k + 1, Angle::default());
    for i in 0..count {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let (from, to) = (system.lo[i], (i + k).min(count - 1));
        gather_row(n, lu, ctrl, i, from, to, pts, ws);
        let angles = &mut angles[..ws.len()];
        let e_i = &resid[i * n..(i + 1) * n];
        let rhs_i = &mut system.rhs[i * n..(i + 1) * n];
        let kept = match lin {
            Linearise::Curve(Some(rows)) => {
                match linearised_row(d, lu, i, from, to, &rows[i], e_i, rhs_i, angles) {
                    Some((q, used)) if used == angles.len() => Some(q),
                    _ => None,
                }
            }
            _ => None,
        };
        let s_i = match kept {
            Some(q) => q,
            None if row_rhs(d, lin, pts, ws, s_i, e_i, rhs_i, angles, largest_rhs) => s_i,
            None => return false,
        };
        let mut used = 0;
        for j in from..=to {
            if lu.entry(i, j) == 0.0 {
                continue;
            }
            let b = system.at(nn, i, j);
            log_derivative_add(
                d,
                s_i,
                &ctrl[j * n..(j + 1) * n],
                &angles[used],
                ws[used],
                &mut system.blocks[b..b + nn],
            );
            used += 1;
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        let b = system.at(nn, i, i);
        let blk = &mut system.blocks[b..b + nn];
        for a in 0..n {
            for c in 0..n {
                blk[a * n + c] += s_i[a] * p_i[c];
            }
        }
    }
    if !system.factor(d) || !system.solve(d) {
        return false;
    }
    resid.copy_from_slice(&system.rhs);
    true
}

/// A chord step: [`newton_step`]'s system with the Jacobian factored by the
/// last call (at the previous control points) and the right-hand side of
/// `lin` at the current control points (`H_i e_i` at the curve points, or
/// `-F_i` at the targets). Replaces `resid` by the step and
/// returns `true`, or returns `false` (leaving `resid` alone) like
/// [`newton_step`].
pub(super) fn chord_step<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut BlockWork,
    lin: Linearise,
) -> bool {
    let n = d.n();
    let count = lu.n;
    let k = lu.k;
    let BlockWork {
        system,
        pts,
        ws,
        angles,
        largest_rhs,
        ..
    } = work;
    *largest_rhs = 0.0;
    for i in 0..count {
        let (from, to) = (system.lo[i], (i + k).min(count - 1));
        let e_i = &resid[i * n..(i + 1) * n];
        let rhs_i = &mut system.rhs[i * n..(i + 1) * n];
        if let Linearise::Curve(Some(rows)) = lin {
            if linearised_row(d, lu, i, from, to, &rows[i], e_i, rhs_i, angles).is_some() {
                continue;
            }
        }
        gather_row(n, lu, ctrl, i, from, to, pts, ws);
        let s_i = &on_curve[i * n..(i + 1) * n];
        let angles = &mut angles[..ws.len()];
        if !row_rhs(d, lin, pts, ws, s_i, e_i, rhs_i, angles, largest_rhs) {
            return false;
        }
    }
    if !system.solve(d) {
        return false;
    }
    resid.copy_from_slice(&system.rhs);
    true
}

/// The control points of non-zero weight in row `i` of `lu` (columns
/// `from..=to`) into `pts`, and their weights, normalised to sum 1, into
/// `ws`: the average whose point `s_i` is.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn gather_row(
    n: usize,
    lu: &BandedLu,
    ctrl: &[f64],
    i: usize,
    from: usize,
    to: usize,
    pts: &mut Vec<f64>,
    ws: &mut Vec<f64>,
) {
    pts.clear();
    ws.clear();
    for j in from..=to {
        let w = lu.entry(i, j);
        if w != 0.0 {
            pts.extend_from_slice(&ctrl[j * n..(j + 1) * n]);
            ws.push(w);
        }
    }
    let sum: f64 = ws.iter().sum();
    ws.iter_mut().for_each(|w| *w /= sum);
}

/// Row `i`'s right-hand side evaluated afresh at `s_i` (no kept row): with
/// [`Linearise::Target`] `-F_i` (its size raising `largest`), with
/// [`Linearise::Curve`] `H_i e_i`; the angles from `s_i` to `pts` go to
/// `angles`. `false` where it cannot be had (see [`conditions_at`] and
/// `hessian_apply`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn row_rhs<D: Dim>(
    d: D,
    lin: Linearise,
    pts: &[f64],
    ws: &[f64],
    s_i: &[f64],
    e_i: &[f64],
    rhs_i: &mut [f64],
    angles: &mut [Angle],
    largest: &mut f64,
) -> bool {
    match lin {
        Linearise::Target => conditions_at(d, pts, ws, s_i, rhs_i, angles)
            .map(|f| *largest = largest.max(f))
            .is_some(),
        Linearise::Curve(_) => crate::average::hessian_apply(d, pts, ws, s_i, e_i, rhs_i, angles),
    }
}

/// Where [`newton_step`] linearises row `i` and takes its right-hand side
/// from.
#[derive(Debug, Clone, Copy)]
pub(super) enum Linearise<'r> {
    /// At the curve point `s_i` (`on_curve`), the right-hand side `H_i e_i`
    /// for the miss `e_i` in `resid`; with rows, where and as their sample
    /// solves left them ([`linearised_row`]).
    Curve(Option<&'r [Row]>),
    /// At the target `c_i` (passed as `on_curve`), the right-hand side
    /// `-F_i = -sum_j N_j(t_i) l_(c_i)(p_j)` ([`conditions_at`]): Newton's
    /// method on the interpolation conditions themselves (`resid` is not
    /// read). The matrix is the same one, evaluated at `c_i`.
    Target,
}

/// `out = -sum_j w_j l_q(p_j)` (minus the gradient of the averaged squared
/// distance at `q`: zero exactly where `q` is the weighted average of the
/// unit `points`, given that one exists) and the angles from `q` to the
/// points in `angles`. Returns `|out|`, or `None` when a point is at least
/// a right angle from `q` (the interpolation conditions are then left to
/// the sample solves, which decide whether an average exists) or the result
/// is not finite.
fn conditions_at<D: Dim>(
    d: D,
    points: &[f64],
    weights: &[f64],
    q: &[f64],
    out: &mut [f64],
    angles: &mut [Angle],
) -> Option<f64> {
    let n = d.n();
    let (q, out) = (&q[..n], &mut out[..n]);
    out.fill(0.0);
    for ((p, &w), a) in points.chunks_exact(n).zip(weights).zip(angles.iter_mut()) {
        let p = &p[..n];
        let c = dot(p, q);
        if !(c > 0.0) {
            return None;
        }
        let mut r = d.vector();
        let r = &mut r.as_mut()[..n];
        for k in 0..n {
            r[k] = p[k] - c * q[k];
        }
        let sn = norm(r);
        let theta = atan2_nonneg(sn, c);
        *a = Angle { theta, s: sn, c };
        let f = if sn > 0.0 { w * theta / sn } else { w };
        for k in 0..n {
            out[k] -= f * r[k];
        }
    }
    let size = norm(out);
    size.is_finite().then_some(size)
}

/// A step of [`direct_newton`] that lands within this (radians, up to a
/// modest constant) is its last: a Newton step of at most `1e-9` rad (the
/// next miss is about its square), a chord step whose length times the
/// factor's distance is as small. The sample solves then confirm it.
const DIRECT_LANDING: f64 = 1e-18;

/// Once the control points are within this (radians) of where the matrix
/// was last factored, [`direct_newton`] takes chord steps with that factor:
/// each lowers `|F|` by a factor of about this distance times a modest
/// constant (the matrix's relative change), and costs the right-hand side
/// and the two triangular solves instead of the assembly and factoring.
const DIRECT_CHORD_MOVE: f64 = 1e-4;

/// Newton's method on the interpolation conditions `F_i(p) = sum_j
/// N_j(t_i) l_(c_i)(p_j) = 0` (the target `c_i` is then a critical point of
/// the averaged squared distance to the control points `p_j` weighted by
/// `N_j(t_i)`), from the control points in `ctrl`. No average is solved on
/// the way: a step costs the assembly and factoring of the Newton system at
/// the targets, or, once the control points are within
/// [`DIRECT_CHORD_MOVE`] of where it was last factored, only its right-hand
/// side and solves (a chord step).
///
/// Stops after a step that lands within [`DIRECT_LANDING`] or after `cap`
/// steps; where a step cannot be taken or the largest `|F_i|` fails to fall,
/// it stops with `ctrl` back at the iterate before the last step (the start,
/// or one of smaller `|F|`). Returns the steps taken. `ctrl` is left for
/// [`solve_control_points`]' sample solves to verify: a critical point that
/// is not the average, or a miss the steps did not remove, is theirs to
/// find and mend. `keep` and `step` are scratch.
#[allow(clippy::too_many_arguments)]
pub(super) fn direct_newton<D: Dim>(
    d: D,
    lu: &BandedLu,
    targets: &[f64],
    ctrl: &mut [f64],
    step: &mut [f64],
    keep: &mut Vec<f64>,
    work: &mut BlockWork,
    cap: usize,
) -> usize {
    let mut largest = f64::INFINITY;
    let mut steps = 0;
    // How far the control points moved since the factored matrix's point.
    let mut since_factored = f64::INFINITY;
    keep.clear();
    keep.extend_from_slice(ctrl);
    while steps < cap {
        let chord = since_factored <= DIRECT_CHORD_MOVE;
        let ok = if chord {
            chord_step(d, lu, ctrl, targets, step, work, Linearise::Target)
        } else {
            newton_step(d, lu, ctrl, targets, step, work, Linearise::Target)
        };
        // A step that cannot be taken (a control point a right angle or
        // more from a target, a vanishing pivot) or that does not lower the
        // largest |F_i| follows one that went too far: back to where that
        // one started, the best iterate known.
        if !ok || !(work.largest_rhs < largest) {
            ctrl.copy_from_slice(keep);
            break;
        }
        if !chord {
            since_factored = 0.0;
        }
        largest = work.largest_rhs;
        keep.copy_from_slice(ctrl);
        steps += 1;
        let moved = exp_step_all(d, ctrl, step, 1.0);
        // Where this step lands, from its rate: quadratic for a Newton
        // step, linear with the factor's distance for a chord step (up to
        // modest constants).
        let landing = moved * if chord { since_factored } else { moved };
        since_factored += moved;
        if landing <= DIRECT_LANDING {
            break;
        }
    }
    steps
}

/// What the last sample solve for one interpolated point left: its carry
/// (the point last evaluated, the angles there, the Hessian's factor) and
/// the index of its first blended control point.
#[derive(Debug)]
pub(super) struct Row {
    pub(super) carry: AngleCarry,
    pub(super) first: usize,
}

impl Default for Row {
    fn default() -> Self {
        Row {
            carry: AngleCarry::keeping_factor(),
            first: 0,
        }
    }
}

/// Row `i` of the Newton system from what its sample solve left in `row`:
/// `rhs_i = H(q_i) e_i` by the kept factor, and in `angles` the angles from
/// `q_i` to the control points `from..=to` of non-zero weight in `lu`'s
/// row, in order. Returns `q_i` and the number of angles written, or `None`
/// (with `rhs_i` and `angles` unspecified) when the solve kept no factor or
/// an angle is missing; the caller then evaluates the Hessian at `s_i`
/// instead.
#[allow(clippy::too_many_arguments)]
#[inline]
fn linearised_row<'r, D: Dim>(
    d: D,
    lu: &BandedLu,
    i: usize,
    from: usize,
    to: usize,
    row: &'r Row,
    e_i: &[f64],
    rhs_i: &mut [f64],
    angles: &mut [Angle],
) -> Option<(&'r [f64], usize)> {
    let (q, kept, factor) = row.carry.linearisation()?;
    let mut used = 0;
    for j in from..=to {
        if lu.entry(i, j) == 0.0 {
            continue;
        }
        let a = kept.get(j.checked_sub(row.first)?)?;
        if a.theta.is_nan() || used == angles.len() {
            return None;
        }
        angles[used] = *a;
        used += 1;
    }
    factor_apply(d, factor, q, e_i, rhs_i).then_some((q, used))
}

/// A chord step is taken when the previous miss times the current one is at
/// most this (radians squared): it then lands within a small multiple of
/// that product of the solution, far below the default tolerance.
pub(super) const CHORD_PRODUCT: f64 = 1e-17;

/// Buffers of [`newton_step`], kept across iterations.
#[derive(Debug, Default)]
pub(super) struct BlockWork {
    /// With [`Linearise::Target`], the largest `|F_i|` of the last step
    /// (radians).
    largest_rhs: f64,
    /// The Newton system over its block profile, factored in place.
    pub(super) system: BlockLu,
    pts: Vec<f64>,
    ws: Vec<f64>,
    angles: Vec<Angle>,
    /// Whether `system` holds the block profile of the collocation matrix
    /// the steps are for (see [`BlockWork::new_matrix`]).
    laid_out: bool,
}

impl BlockWork {
    /// Forgets the block profile: the next [`newton_step`] is for another
    /// collocation matrix (the next interpolation) and lays its profile out
    /// afresh. Every step until then must be for the same matrix.
    pub(super) fn new_matrix(&mut self) {
        self.laid_out = false;
    }
}

/// Replaces the residuals `e_i = l_(s_i)(c_i)` in `resid` by the Newton
/// step for the control points. Linearising `s_i = avg(p, N(t_i))` by the
/// implicit function theorem, `ds_i = H_i^(-1) sum_j N_j(t_i) D_ij dp_j`, where
/// `H_i` is the Hessian of the averaged squared distance at `s_i` and `D_ij`
/// the derivative of `l_(s_i)(p)` with respect to `p` at `p_j`: `1` along the
/// geodesic from `s_i` (carrying `p_j`'s outward direction to `s_i`'s) and
/// `theta / sin(theta)` across it. Near the solution `d l_s(c_i) / ds = -I`,
/// so the step solves
///
/// ```text
/// sum_j N_j(t_i) D_ij x_j + s_i (p_i . x_i) = H_i e_i      (i = 0..n)
/// ```
///
/// in ambient coordinates; the `s_i (p_i . x_i)` term, normal to the rest of
/// row `i`, makes `x_i` tangent at `p_i`. The matrix is block banded (blocks
/// of `d + 1`, block bandwidth `k`) and is solved by banded elimination
/// without pivoting. Returns `false` (leaving `resid` as it was) when a pivot
/// vanishes or `H_i` is not positive definite; the caller then takes the
/// collocation step.
#[cfg(test)]
fn newton_step_band<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &mut [f64],
    work: &mut NewtonWork,
) -> bool {
    if !assemble_band(d, lu, ctrl, on_curve, resid, work) {
        return false;
    }
    let n = d.n();
    let size = lu.n * n;
    let bw = (lu.k + 1) * n - 1;
    let width = 2 * bw + 1;
    let NewtonWork {
        m,
        rhs,
        first_col,
        first_row,
        row_last,
        col_last,
        ..
    } = work;
    let at = |r: usize, c: usize| r * width + (c + bw - r);
    // Elimination of column r touches rows r+1..=row_last[r] (those whose
    // profile starts at or before r) and columns r+1..=col_last[r]; both are
    // non-decreasing in r and within the band.
    row_last.clear();
    row_last.resize(size, 0);
    col_last.clear();
    col_last.resize(size, 0);
    {
        let mut i = 0;
        let mut c = 0;
        for r in 0..size {
            while i + 1 < size && first_col[(i + 1) / n] * n <= r {
                i += 1;
            }
            while c + 1 < size && first_row[(c + 1) / n] * n <= r {
                c += 1;
            }
            row_last[r] = i.max(r).min(r + bw);
            col_last[r] = c.max(r).min(r + bw);
        }
    }
    // Banded Gaussian elimination without pivoting. Row i's entries in
    // columns r+1..=last are contiguous in band storage, as are row r's.
    for r in 0..size {
        let piv = m[at(r, r)];
        if !(piv.abs() > 1e-12) {
            return false;
        }
        let len = col_last[r] - r;
        for i in r + 1..=row_last[r] {
            let f = m[at(i, r)] / piv;
            if f == 0.0 {
                continue;
            }
            let (head, tail) = m.split_at_mut(i * width);
            let from = at(r, r + 1);
            let row_r = &head[from..from + len];
            let to = r + 1 + bw - i;
            tail[to..to + len]
                .iter_mut()
                .zip(row_r)
                .for_each(|(a, b)| *a -= f * b);
            rhs[i] -= f * rhs[r];
        }
    }
    for r in (0..size).rev() {
        let mut v = rhs[r];
        for c in r + 1..=col_last[r] {
            v -= m[at(r, c)] * rhs[c];
        }
        rhs[r] = v / m[at(r, r)];
    }
    if rhs.iter().any(|x| !x.is_finite()) {
        return false;
    }
    resid.copy_from_slice(rhs);
    true
}

/// The Newton system of [`newton_step_band`] in band storage (`work.m`,
/// row `r` at `r * width`, column `c` at offset `c + bw - r`, with
/// `bw = (k + 1)(d + 1) - 1` and `width = 2 bw + 1`) and its right-hand side
/// `H_i e_i` (`work.rhs`), before elimination; also the block profile
/// (`work.first_col`, `work.first_row`). `false` when `H_i` is not positive
/// definite.
#[cfg(test)]
fn assemble_band<D: Dim>(
    d: D,
    lu: &BandedLu,
    ctrl: &[f64],
    on_curve: &[f64],
    resid: &[f64],
    work: &mut NewtonWork,
) -> bool {
    let n = d.n();
    let count = lu.n;
    let k = lu.k;
    let size = count * n;
    let bw = (k + 1) * n - 1;
    let width = 2 * bw + 1;
    let NewtonWork {
        m,
        rhs,
        dblock,
        pts,
        ws,
        angles,
        first_col,
        first_row,
        ..
    } = work;
    // The block profile: block row i is non-zero from block column
    // first_col[i] on (the first basis function non-zero at t_i, or i), and
    // block column j from block row first_row[j] on. Elimination without
    // pivoting fills in only inside this envelope, so its loops run over
    // it instead of the full band: for points at the knots of uniform
    // knots (three basis functions per row) that is about half the band.
    first_col.clear();
    first_col.resize(count, usize::MAX);
    first_row.clear();
    first_row.resize(count, usize::MAX);
    m.clear();
    m.resize(size * width, 0.0);
    rhs.clear();
    rhs.resize(size, 0.0);
    dblock.resize(n * n, 0.0);
    angles.resize(2 * k + 1, Angle::default());
    let at = |r: usize, c: usize| r * width + (c + bw - r);
    for i in 0..count {
        let s_i = &on_curve[i * n..(i + 1) * n];
        let (lo, hi) = (i.saturating_sub(k), (i + k).min(count - 1));
        gather_row(n, lu, ctrl, i, lo, hi, pts, ws);
        let angles = &mut angles[..ws.len()];
        if !crate::average::hessian_apply(
            d,
            pts,
            ws,
            s_i,
            &resid[i * n..(i + 1) * n],
            &mut rhs[i * n..(i + 1) * n],
            angles,
        ) {
            return false;
        }
        let mut used = 0;
        first_col[i] = first_col[i].min(i);
        first_row[i] = first_row[i].min(i);
        for j in lo..=hi {
            if lu.entry(i, j) == 0.0 {
                continue;
            }
            let w = ws[used];
            first_col[i] = first_col[i].min(j);
            first_row[j] = first_row[j].min(i);
            dblock.fill(0.0);
            log_derivative_add(
                d,
                s_i,
                &ctrl[j * n..(j + 1) * n],
                &angles[used],
                1.0,
                dblock,
            );
            used += 1;
            for a in 0..n {
                for b in 0..n {
                    m[at(i * n + a, j * n + b)] += w * dblock[a * n + b];
                }
            }
        }
        let p_i = &ctrl[i * n..(i + 1) * n];
        for a in 0..n {
            for b in 0..n {
                m[at(i * n + a, i * n + b)] += s_i[a] * p_i[b];
            }
        }
    }
    true
}

/// Buffers of [`newton_step_band`], kept across iterations.
#[cfg(test)]
#[derive(Debug, Default)]
struct NewtonWork {
    m: Vec<f64>,
    rhs: Vec<f64>,
    dblock: Vec<f64>,
    pts: Vec<f64>,
    ws: Vec<f64>,
    angles: Vec<Angle>,
    first_col: Vec<usize>,
    first_row: Vec<usize>,
    row_last: Vec<usize>,
    col_last: Vec<usize>,
}

#[cfg(test)]
mod tests {
    use super::super::params::{averaged_knots, collocation, parameters, Parametrization};
    use super::*;
    use crate::bspline::KnotVector;
    use crate::dim::dispatch_dim;
    use crate::iteration::Iteration;
    use crate::linalg::dense_solve;
    use crate::sphere::{angle, log_map};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    /// `count` unit points in order along a wavy path of `spread` radians
    /// around a random centre in `R^dim`.
    fn path(seed: u64, dim: usize, count: usize, spread: f64) -> Vec<f64> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let gauss = |rng: &mut rand::rngs::StdRng| -> Vec<f64> {
            (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect()
        };
        let c = gauss(&mut rng);
        let (u, v) = (gauss(&mut rng), gauss(&mut rng));
        (0..count)
            .flat_map(|i| {
                let f = (i as f64 + rng.random_range(-0.3..0.3)) / (count - 1) as f64 - 0.5;
                let side = rng.random_range(-0.3..0.3);
                let mut p: Vec<f64> = (0..dim)
                    .map(|k| c[k] / norm(&c) + spread * (f * u[k] + side * f * v[k]))
                    .collect();
                let l = norm(&p);
                p.iter_mut().for_each(|x| *x /= l);
                p
            })
            .collect()
    }

    /// `F_i = sum_j N_j(t_i) l_(c_i)(p_j)` (targets `c_i`, control points
    /// `p_j`) for every row, flat, from the crate's log map (not
    /// `conditions_at`).
    fn own_conditions(n: usize, lu: &BandedLu, targets: &[f64], ctrl: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; lu.n * n];
        let mut l = vec![0.0; n];
        for (i, f) in out.chunks_exact_mut(n).enumerate() {
            let p = &targets[i * n..(i + 1) * n];
            let sum: f64 = (0..lu.n).map(|j| lu.entry(i, j)).sum();
            for j in 0..lu.n {
                let w = lu.entry(i, j) / sum;
                if w != 0.0 {
                    log_map(p, &ctrl[j * n..(j + 1) * n], &mut l);
                    f.iter_mut().zip(&l).for_each(|(fk, lk)| *fk += w * lk);
                }
            }
        }
        out
    }

    fn largest_row(n: usize, v: &[f64]) -> f64 {
        v.chunks_exact(n).map(norm).fold(0.0, f64::max)
    }

    /// A random path (see [`path`]) and the solver's Euclidean start for it.
    fn random_start(
        seed: u64,
        n: usize,
        count: usize,
        degree: usize,
        spread: f64,
        uniform: bool,
    ) -> Option<(Vec<f64>, BandedLu, Vec<f64>)> {
        let targets = path(seed, n, count, spread);
        let kind = if uniform {
            Parametrization::Uniform
        } else {
            Parametrization::Chordal
        };
        let (lu, ctrl) = euclidean_start(n, &targets, degree, kind)?;
        Some((targets, lu, ctrl))
    }

    /// The Euclidean start of the solver for `targets`: its collocation
    /// matrix and the control points.
    fn euclidean_start(
        n: usize,
        targets: &[f64],
        degree: usize,
        kind: Parametrization,
    ) -> Option<(BandedLu, Vec<f64>)> {
        let t = parameters(targets, n, kind).ok()?;
        let count = t.len();
        let degree = degree.min(count - 1);
        let knots = KnotVector::new(averaged_knots(&t, degree), degree, count).ok()?;
        let lu = collocation(&t, &knots).ok()?;
        let mut ctrl = targets.to_vec();
        dispatch_dim!(n, |d| lu.solve(d, &mut ctrl));
        for p in ctrl.chunks_exact_mut(n) {
            let l = norm(p);
            p.iter_mut().for_each(|x| *x /= l);
        }
        Some((lu, ctrl))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// `conditions_at` is minus the weighted sum of log maps (the
        /// crate's `log_map`, written apart from it), and vanishes at the
        /// weighted average.
        #[test]
        fn conditions_are_the_averaging_gradient(
            seed in any::<u64>(),
            n in 2usize..=5,
            m in 2usize..=8,
            spread in 1e-6f64..1.4,
        ) {
            let pts = path(seed, n, m, spread);
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 1);
            let mut ws: Vec<f64> = (0..m).map(|_| rng.random_range(0.05..1.0)).collect();
            let sum: f64 = ws.iter().sum();
            ws.iter_mut().for_each(|w| *w /= sum);
            let rows: Vec<&[f64]> = pts.chunks_exact(n).collect();
            let avg = crate::weighted_average(&rows, &ws, &Iteration::default()).unwrap();
            let q = &pts[..n];
            let mut own = vec![0.0; n];
            let mut l = vec![0.0; n];
            for (p, w) in rows.iter().zip(&ws) {
                log_map(q, p, &mut l);
                own.iter_mut().zip(&l).for_each(|(o, lk)| *o -= w * lk);
            }
            let mut out = vec![0.0; n];
            let mut angles = vec![Angle::default(); m];
            let size = dispatch_dim!(n, |d| conditions_at(d, &pts, &ws, q, &mut out, &mut angles));
            if let Some(size) = size {
                let gap = own.iter().zip(&out).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                prop_assert!(gap <= 8.0 * f64::EPSILON * spread.max(1e-300) + 1e-300, "gap {gap:e}");
                prop_assert!((size - norm(&own)).abs() <= 8.0 * f64::EPSILON * spread + 1e-300);
                for (a, p) in angles.iter().zip(&rows) {
                    prop_assert!((a.theta - angle(q, p)).abs() <= 4.0 * f64::EPSILON * (1.0 + a.theta));
                }
            } else {
                // Refused only where a point is a right angle or more away.
                prop_assert!(rows.iter().any(|p| dot(p, q) <= 0.0));
            }
            let at = dispatch_dim!(n, |d| conditions_at(d, &pts, &ws, &avg.point, &mut out, &mut angles));
            match at {
                Some(f) => prop_assert!(f <= 1e-14, "|F| at the average {f:e}"),
                None => prop_assert!(rows.iter().any(|p| dot(p, &avg.point) <= 0.0)),
            }
        }

        /// The step of `newton_step` at the targets is Newton's step for
        /// the interpolation conditions: the derivative of `F` along it,
        /// by central differences of `F` computed with the crate's log map,
        /// is `-F` (`J x = -F`), to the differences' own error. A matrix
        /// off by a relative `1e-3` fails it.
        #[test]
        fn target_step_is_newtons_step_for_the_conditions(
            seed in any::<u64>(),
            n in 2usize..=5,
            count in 3usize..=16,
            degree in 1usize..=5,
            spread in 0.05f64..1.2,
            uniform in any::<bool>(),
        ) {
            let Some((targets, lu, ctrl)) = random_start(seed, n, count, degree, spread, uniform) else {
                return Ok(());
            };
            let f0 = own_conditions(n, &lu, &targets, &ctrl);
            let size = largest_row(n, &f0);
            if size < 1e-8 {
                // Linear curves, and others the Euclidean start already
                // interpolates: nothing to differentiate against.
                return Ok(());
            }
            let mut work = BlockWork::default();
            let mut step = vec![0.0; targets.len()];
            let ok = dispatch_dim!(n, |d| newton_step(d, &lu, &ctrl, &targets, &mut step, &mut work, Linearise::Target));
            prop_assume!(ok);
            // F is a sum of log maps up to about `spread` long that cancel
            // down to `size`: the two computations agree to their rounding.
            let agree = 64.0 * f64::EPSILON * (1.0 + spread);
            prop_assert!((work.largest_rhs - size).abs() <= agree, "{:e} {size:e}", work.largest_rhs);
            let h = 1e-4 / largest_row(n, &step);
            let moved = |alpha: f64| {
                let mut c = ctrl.clone();
                dispatch_dim!(n, |d| exp_step_all(d, &mut c, &step, alpha));
                own_conditions(n, &lu, &targets, &c)
            };
            let (plus, minus) = (moved(h), moved(-h));
            let gap = (0..f0.len())
                .map(|k| ((plus[k] - minus[k]) / (2.0 * h) + f0[k]).abs())
                .fold(0.0, f64::max);
            prop_assert!(gap <= 1e-5 * size, "|J x + F| {gap:e}, |F| {size:e}");
        }

        /// The direct iteration (full steps, then chord steps) either ends
        /// on the interpolation conditions (`|F_i|` from the crate's log map
        /// at the rounding floor) or hands back control points no worse
        /// than its start.
        #[test]
        fn direct_newton_lands_on_the_conditions(
            seed in any::<u64>(),
            n in 2usize..=5,
            count in 3usize..=16,
            degree in 1usize..=5,
            spread in 0.05f64..1.2,
            uniform in any::<bool>(),
        ) {
            let Some((targets, lu, mut ctrl)) = random_start(seed, n, count, degree, spread, uniform) else {
                return Ok(());
            };
            let (mut step, mut keep) = (vec![0.0; targets.len()], Vec::new());
            let mut work = BlockWork::default();
            let start = largest_row(n, &own_conditions(n, &lu, &targets, &ctrl));
            let steps = dispatch_dim!(n, |d| direct_newton(d, &lu, &targets, &mut ctrl, &mut step, &mut keep, &mut work, 50));
            let left = largest_row(n, &own_conditions(n, &lu, &targets, &ctrl));
            prop_assert!(left <= 1e-15 || left <= start, "{steps} steps: |F| {start:e} -> {left:e}");
        }
    }

    /// Both Newton steps (whether each was taken, and the step) and the
    /// condition number of the system they solve.
    struct Steps {
        ok_block: bool,
        block: Vec<f64>,
        ok_band: bool,
        band: Vec<f64>,
        kappa: f64,
    }

    /// Both Newton steps from the same state: the Euclidean start, the
    /// curve points there (averages of the blended control points) and the
    /// residuals to the targets. `None` when that state has no average.
    fn both_steps<D: Dim>(
        d: D,
        targets: &[f64],
        degree: usize,
        kind: Parametrization,
    ) -> Option<Steps> {
        let n = d.n();
        let (lu, ctrl) = euclidean_start(n, targets, degree, kind)?;
        let count = lu.n;
        let mut on_curve = vec![0.0; count * n];
        let mut resid = vec![0.0; count * n];
        for i in 0..count {
            let (pts, ws): (Vec<&[f64]>, Vec<f64>) = (0..count)
                .filter(|&j| lu.entry(i, j) != 0.0)
                .map(|j| (&ctrl[j * n..(j + 1) * n], lu.entry(i, j)))
                .unzip();
            let avg = crate::weighted_average(&pts, &ws, &Iteration::default()).ok()?;
            on_curve[i * n..(i + 1) * n].copy_from_slice(&avg.point);
            log_map(
                &avg.point,
                &targets[i * n..(i + 1) * n],
                &mut resid[i * n..(i + 1) * n],
            );
        }
        let kappa = condition_number(d, &lu, &ctrl, &on_curve, &resid)?;
        let (mut block, mut band) = (resid.clone(), resid.clone());
        let ok_block = newton_step(
            d,
            &lu,
            &ctrl,
            &on_curve,
            &mut block,
            &mut BlockWork::default(),
            Linearise::Curve(None),
        );
        let ok_band = newton_step_band(
            d,
            &lu,
            &ctrl,
            &on_curve,
            &mut band,
            &mut NewtonWork::default(),
        );
        Some(Steps {
            ok_block,
            block,
            ok_band,
            band,
            kappa,
        })
    }

    /// The infinity-norm condition number `||J|| ||J^(-1)||` of the Newton
    /// system that both steps solve, from its dense copy (the band
    /// assembly) inverted by partial pivoting (`dense_solve`, another
    /// elimination than either step's). `None` when `H_i` is not positive
    /// definite or the matrix is singular.
    fn condition_number<D: Dim>(
        d: D,
        lu: &BandedLu,
        ctrl: &[f64],
        on_curve: &[f64],
        resid: &[f64],
    ) -> Option<f64> {
        let n = d.n();
        let size = lu.n * n;
        let bw = (lu.k + 1) * n - 1;
        let width = 2 * bw + 1;
        let mut work = NewtonWork::default();
        if !assemble_band(d, lu, ctrl, on_curve, resid, &mut work) {
            return None;
        }
        let mut dense = vec![0.0; size * size];
        for r in 0..size {
            for c in r.saturating_sub(bw)..(r + bw + 1).min(size) {
                dense[r * size + c] = work.m[r * width + (c + bw - r)];
            }
        }
        let row_sum = |m: &[f64]| {
            m.chunks_exact(size)
                .map(|row| row.iter().map(|x| x.abs()).sum::<f64>())
                .fold(0.0f64, f64::max)
        };
        let norm_j = row_sum(&dense);
        let mut inv = vec![0.0; size * size];
        (0..size).for_each(|i| inv[i * size + i] = 1.0);
        if !dense_solve(&mut dense, size, &mut inv, size) {
            return None;
        }
        Some(norm_j * row_sum(&inv))
    }

    /// Whether both steps were taken (and agree; a disagreement panics).
    fn compare(targets: &[f64], dim: usize, degree: usize, kind: Parametrization) -> bool {
        let got = dispatch_dim!(dim, |d| both_steps(d, targets, degree, kind));
        let Some(Steps {
            ok_block,
            block,
            ok_band,
            band,
            kappa,
        }) = got
        else {
            return false;
        };
        assert_eq!(ok_block, ok_band, "one solver failed, the other did not");
        if !ok_block {
            return false;
        }
        let scale = band.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let diff = block
            .iter()
            .zip(&band)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        // The same elimination without pivoting in another order: rounding
        // differences only. Each solution's forward error is bounded by
        // about size * eps * kappa relative to the solution (a backward
        // stable solve of a system of condition kappa), so their difference
        // by twice that.
        let size = block.len() as f64;
        let bound = 2.0 * size * f64::EPSILON * kappa;
        if std::env::var_os("SPHSPLINE_PRINT_STEP_RATIO").is_some() {
            eprintln!(
                "ratio {:e} kappa {kappa:e}",
                diff / (bound * scale.max(1e-300))
            );
        }
        assert!(
            diff <= bound * scale.max(1e-300),
            "block and band Newton steps differ by {diff:e} (scale {scale:e}, \
             condition number {kappa:e}, bound {bound:e} relative)"
        );
        true
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn block_newton_step_equals_the_band_step(
            seed in any::<u64>(),
            dim in 2usize..=5,
            count in 2usize..=16,
            degree in 1usize..=5,
            spread in 0.01f64..1.6,
            kind in 0usize..3,
        ) {
            let kind = [
                Parametrization::Uniform,
                Parametrization::Chordal,
                Parametrization::Centripetal,
            ][kind];
            compare(&path(seed, dim, count, spread), dim, degree, kind);
        }
    }

    /// Regression (found by `block_newton_step_equals_the_band_step` on
    /// 2026-12-17): a degree-5 chordal curve through 8 points on `S^1`,
    /// where the steps differ by 1.2e-10 relative: its Newton system's
    /// condition number is large, and the old fixed tolerance (1e-12
    /// relative) did not allow for it.
    #[test]
    fn block_newton_step_equals_the_band_step_on_an_ill_conditioned_system() {
        let p = path(1764351490437709116, 2, 8, 1.2559006068065186);
        assert!(compare(&p, 2, 5, Parametrization::Chordal));
    }

    #[test]
    fn block_newton_step_equals_the_band_step_on_the_authors_workload() {
        // Uniform cubic, 12 points (block tridiagonal inside the profile),
        // every degree on 12 chordal points, and a Dyn dimension (6): every
        // case must reach the comparison.
        for seed in 0..20 {
            for dim in [3, 4] {
                let p = path(seed, dim, 12, 0.9);
                assert!(compare(&p, dim, 3, Parametrization::Uniform));
                for degree in 1..=5 {
                    assert!(compare(&p, dim, degree, Parametrization::Chordal));
                }
            }
            assert!(compare(
                &path(seed, 6, 9, 0.8),
                6,
                3,
                Parametrization::Chordal
            ));
        }
    }
}
