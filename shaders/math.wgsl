// math.wgsl: the transcendental functions the kernels need, written out as
// range reduction plus small polynomials in f32.
//
// Why not the built-ins: Vulkan allows f32 `sin`/`cos` an absolute error of
// 2^-11 and `atan2` 4096 ulp, and lavapipe's `acos` is off by 1.6e-4; the
// kernels must reach 1e-6 rad on every adapter. Only + - * / sqrt and select
// are used here (all correctly rounded or within a few ulp on Vulkan), no
// built-in trigonometry. Rust twin of nothing: tests/gpu.rs measures these
// functions on the device against f64 (`gpu_math_functions_are_accurate`).
//
// The kernels follow fdlibm/FreeBSD msun (s_atanf.c, k_sinf.c, k_cosf.c):
// - atan on [-1, 1]: reduction by atan(x) = atan(c) + atan((x - c)/(1 + c x))
//   for c in {0, 1/2, 1}, then the odd minimax polynomial of s_atanf.c
//   (5 coefficients) on |x| <= 7/16;
// - sin and cos on [-pi/4, pi/4]: the minimax polynomials of k_sinf.c and
//   k_cosf.c (4 coefficients each), after Cody-Waite reduction by pi/2.
// Measured on lavapipe (tests/gpu.rs, `gpu_math_functions_are_accurate`):
// atan2 within 2.5 x 2^-24 relative (2.6e-7 rad absolute, one ulp of pi, near
// pi); sin and cos within 1.3e-7 absolute on [-pi, pi]; sin(x)/x within
// 2.9 x 2^-24 relative on [0, pi/2].

// pi and pi/2 as hi + lo pairs: hi carries the leading 24 bits, lo the rest,
// so that pi - a and pi/2 - a keep full precision.
const PI_HI: f32 = 3.1415925026e+00;
const PI_LO: f32 = 1.5099578832e-07;
const PIO2_HI: f32 = 1.5707962513e+00;
const PIO2_LO: f32 = 7.5497894159e-08;

// atan(1/2) and atan(1) as hi + lo pairs (s_atanf.c).
const ATAN_HALF_HI: f32 = 4.6364760399e-01;
const ATAN_HALF_LO: f32 = 5.0121582440e-09;
const ATAN_ONE_HI: f32 = 7.8539812565e-01;
const ATAN_ONE_LO: f32 = 3.7748947079e-08;

// Odd minimax polynomial for atan on |x| <= 7/16 (s_atanf.c):
// atan(x) = x - x (z (T0 + w (T2 + w T4)) + w (T1 + w T3)), z = x^2, w = z^2.
const AT0: f32 = 3.3333328366e-01;
const AT1: f32 = -1.9999158382e-01;
const AT2: f32 = 1.4253635705e-01;
const AT3: f32 = -1.0648017377e-01;
const AT4: f32 = 6.1687607318e-02;

// sin(x) = x + x^3 (S1 + z S2 + z^2 (S3 + z S4)) on |x| <= pi/4 (k_sinf.c).
const S1: f32 = -0.166666666416265235595;
const S2: f32 = 0.0083333293858894631756;
const S3: f32 = -0.000198393348360966317347;
const S4: f32 = 0.0000027183114939898219064;

// cos(x) = 1 + z C0 + z^2 C1 + z^3 (C2 + z C3) on |x| <= pi/4 (k_cosf.c).
const C0: f32 = -0.499999997251031003120;
const C1: f32 = 0.0416666233237390631894;
const C2: f32 = -0.00138867637746099294692;
const C3: f32 = 0.0000243904487962774090654;

// Cody-Waite split of pi/2: PIO2_A has 12 significant bits, so k * PIO2_A is
// exact for the small k used here, and x - k * PIO2_A is exact (Sterbenz).
const PIO2_A: f32 = 1.5703125;
const PIO2_B: f32 = 4.8382679233e-04;
const TWO_OVER_PI: f32 = 0.63661977236758134;

// atan(x) for |x| <= 1, within about 1 ulp.
//
// Branch-free, one division: llvmpipe (and GPUs on divergent lanes) runs
// both sides of every branch, so each reduction is chosen by `select`.
fn atan_unit(x: f32) -> f32 {
    let ax = abs(x);
    // Reduce: c = 0 (ax < 7/16), 1/2 (ax < 11/16) or 1:
    // y = (ax - c) / (1 + c ax), written as one quotient (ax / 1 when c = 0).
    let mid = ax >= 0.4375;
    let high = ax >= 0.6875;
    let num = select(ax, select(2.0 * ax - 1.0, ax - 1.0, high), mid);
    let den = select(1.0, select(2.0 + ax, ax + 1.0, high), mid);
    let y = num / den;
    let z = y * y;
    let w = z * z;
    let s1 = z * (AT0 + w * (AT2 + w * AT4));
    let s2 = w * (AT1 + w * AT3);
    let hi = select(ATAN_HALF_HI, ATAN_ONE_HI, high);
    let lo = select(ATAN_HALF_LO, ATAN_ONE_LO, high);
    // As in s_atanf.c: hi - ((y (s1 + s2) - lo) - y) keeps the small
    // correction lo from being swamped by hi.
    let reduced = hi - ((y * (s1 + s2) - lo) - y);
    let direct = y - y * (s1 + s2);
    let a = select(direct, reduced, mid);
    return select(a, -a, x < 0.0);
}

// atan2(y, x) in [-pi, pi], without the built-in, branch-free: a = atan(t)
// of the ratio t = min(|x|, |y|) / max(|x|, |y|) in [0, 1], then the octant
// is restored as (base_hi +- a) + base_lo with pi and pi/2 as hi + lo pairs:
// a (|y| <= |x|, x >= 0), pi - a (|y| <= |x|, x < 0), pi/2 - a (|y| > |x|,
// x >= 0), pi/2 + a (|y| > |x|, x < 0). atan2(0, 0) = 0.
fn atan2_poly(y: f32, x: f32) -> f32 {
    let ay = abs(y);
    let ax = abs(x);
    let steep = ay > ax;
    let neg = x < 0.0;
    let a = atan_unit(select(ay, ax, steep) / max(select(ax, ay, steep), 1e-38));
    let base_hi = select(select(0.0, PI_HI, neg), PIO2_HI, steep);
    let base_lo = select(select(0.0, PI_LO, neg), PIO2_LO, steep);
    let r = (base_hi + select(a, -a, steep != neg)) + base_lo;
    return select(r, -r, y < 0.0);
}

// sin and cos on [-pi/4, pi/4].
fn sin_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    let s = z * x;
    return (x + s * (S1 + z * S2)) + s * w * (S3 + z * S4);
}

fn cos_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    return ((1.0 + z * C0) + w * C1) + (w * z) * (C2 + z * C3);
}

// sin(x) / x on [-pi/4, pi/4]: the sin polynomial with one power of x less,
// so it is accurate down to x = 0.
fn sinc_kernel(x: f32) -> f32 {
    let z = x * x;
    let w = z * z;
    return (1.0 + z * (S1 + z * S2)) + z * w * (S3 + z * S4);
}

// Quadrant k (0..3 after masking) and remainder r = x - k pi/2, |r| <= pi/4,
// for 0 <= x < 2^12 pi/2.
struct Reduced {
    k: u32,
    r: f32,
}

fn reduce_pio2(x: f32) -> Reduced {
    let k = u32(x * TWO_OVER_PI + 0.5);
    let kf = f32(k);
    let r = (x - kf * PIO2_A) - kf * PIO2_B;
    return Reduced(k & 3u, r);
}

// (sin x, cos x) of r + k pi/2 from the reduction, quadrant by `select`.
fn quadrant(red: Reduced) -> vec2<f32> {
    let s = sin_kernel(red.r);
    let c = cos_kernel(red.r);
    // k = 0: (s, c); 1: (c, -s); 2: (-s, -c); 3: (-c, s).
    let odd = (red.k & 1u) != 0u;
    let sn = select(s, c, odd);
    let cs = select(c, s, odd);
    return vec2<f32>(select(sn, -sn, red.k >= 2u), select(cs, -cs, red.k == 1u || red.k == 2u));
}

// (sin x, cos x) for |x| < 2^12 pi/2.
fn sincos_poly(x: f32) -> vec2<f32> {
    let sc = quadrant(reduce_pio2(abs(x)));
    return vec2<f32>(select(sc.x, -sc.x, x < 0.0), sc.y);
}

// (cos x, sin(x) / x) for 0 <= x < 2^12 pi/2: the two factors of the
// exponential map exp_q(v) = cos|v| q + (sin|v| / |v|) v. For x <= pi/4 the
// reduction is the identity (k = 0, r = x) and the quotient comes from its
// own polynomial, so x = 0 needs no special case. Branch-free.
fn cos_sinc(x: f32) -> vec2<f32> {
    let small = x <= 0.78539816;
    var red = reduce_pio2(x);
    red.k = select(red.k, 0u, small);
    red.r = select(red.r, x, small);
    let sc = quadrant(red);
    return vec2<f32>(sc.y, select(sc.x / x, sinc_kernel(x), small));
}
