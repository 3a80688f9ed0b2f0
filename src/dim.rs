//! Compile-time or run-time dimension of the ambient space `R^(d+1)`.
//!
//! The numerical kernels are written once, generic over [`Dim`]. With
//! [`Const<3>`] (`S^2`) or [`Const<4>`] (`S^3`) every loop has a constant trip
//! count and all scratch space lives on the stack, which is what makes the
//! fast paths fast; [`Dyn`] serves any other dimension with heap scratch. The
//! arithmetic is the same in both, so both give the same results.

/// The ambient dimension `d + 1` of `S^d`, known at compile time or at run time.
pub(crate) trait Dim: Copy + Send + Sync + 'static {
    /// Scratch vector of length `n()`.
    type Vector: Clone + AsRef<[f64]> + AsMut<[f64]> + Send;
    /// Scratch `n() x n()` matrix, row-major, seen flat through [`Dim::flat`].
    type Matrix: Clone + Send;

    /// The ambient dimension `d + 1`.
    fn n(self) -> usize;
    /// A zero vector.
    fn vector(self) -> Self::Vector;
    /// A zero matrix.
    fn matrix(self) -> Self::Matrix;
    /// The matrix as a flat row-major slice of `n() * n()` entries.
    fn flat(m: &mut Self::Matrix) -> &mut [f64];
}

/// A dimension fixed at compile time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Const<const N: usize>;

/// A dimension known only at run time.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dyn(pub usize);

impl<const N: usize> Dim for Const<N> {
    type Vector = [f64; N];
    type Matrix = [[f64; N]; N];

    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn vector(self) -> [f64; N] {
        [0.0; N]
    }
    #[inline(always)]
    fn matrix(self) -> [[f64; N]; N] {
        [[0.0; N]; N]
    }
    #[inline(always)]
    fn flat(m: &mut [[f64; N]; N]) -> &mut [f64] {
        m.as_flattened_mut()
    }
}

impl Dim for Dyn {
    type Vector = Vec<f64>;
    type Matrix = Vec<f64>;

    #[inline(always)]
    fn n(self) -> usize {
        self.0
    }
    fn vector(self) -> Vec<f64> {
        vec![0.0; self.0]
    }
    fn matrix(self) -> Vec<f64> {
        vec![0.0; self.0 * self.0]
    }
    #[inline(always)]
    fn flat(m: &mut Vec<f64>) -> &mut [f64] {
        m
    }
}

/// Calls `$body` with `$d` bound to the fastest [`Dim`] for ambient dimension
/// `$n`: `Const` for 2, 3 and 4 (`S^1`, `S^2`, `S^3`), `Dyn` otherwise.
macro_rules! dispatch_dim {
    ($n:expr, |$d:ident| $body:expr) => {
        match $n {
            2 => {
                let $d = $crate::dim::Const::<2>;
                $body
            }
            3 => {
                let $d = $crate::dim::Const::<3>;
                $body
            }
            4 => {
                let $d = $crate::dim::Const::<4>;
                $body
            }
            n => {
                let $d = $crate::dim::Dyn(n);
                $body
            }
        }
    };
}
pub(crate) use dispatch_dim;
