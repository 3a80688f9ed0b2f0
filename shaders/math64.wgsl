// math64.wgsl: atan2, sin, cos and sin(x)/x in f64, for the f64 polish
// (polish.wgsl, Precision::F64).
//
// Why not the built-ins: driver f64 transcendentals cannot be trusted (on
// lavapipe f64 `sin` is wrong), and Vulkan sets no precision for them. Only
// + - * / sqrt and select are used here, which lavapipe computes correctly
// rounded in f64. Rust twin: `f64::atan2`, `f64::sin`, `f64::cos`, which
// tests/gpu.rs compares these with on the device to within 2 ulp over the
// ranges the polish uses (`gpu_f64_math_functions_are_accurate`).
//
// The functions follow fdlibm/FreeBSD msun (s_atan.c, k_sin.c, k_cos.c):
// - atan on [0, 1]: reduction by atan(x) = atan(c) + atan((x - c)/(1 + c x))
//   for c in {0, 1/2, 1}, then the odd minimax polynomial of s_atan.c (11
//   coefficients) on |x| <= 7/16;
// - sin and cos on [-pi/4, pi/4]: the minimax polynomials of k_sin.c and
//   k_cos.c (6 coefficients each). The polish only needs them for the
//   length of a Newton step (at most POLISH_MAX_STEP), so there is no
//   argument reduction.

// atan(1/2), atan(1) and pi/2, pi as hi + lo pairs (s_atan.c, e_atan2.c).
const ATAN_HALF_HI_64: f64 = 4.63647609000806093515e-01lf;
const ATAN_HALF_LO_64: f64 = 2.26987774529616870924e-17lf;
const ATAN_ONE_HI_64: f64 = 7.85398163397448278999e-01lf;
const ATAN_ONE_LO_64: f64 = 3.06161699786838301793e-17lf;
const PIO2_HI_64: f64 = 1.57079632679489655800e+00lf;
const PIO2_LO_64: f64 = 6.12323399573676603587e-17lf;
const PI_HI_64: f64 = 3.14159265358979311600e+00lf;
const PI_LO_64: f64 = 1.22464679914735317720e-16lf;

// atan(x) = x - x (z (T0 + w (T2 + ...)) + w (T1 + w (T3 + ...))) on |x| <= 7/16.
const AT64_0: f64 = 3.33333333333329318027e-01lf;
const AT64_1: f64 = -1.99999999998764832476e-01lf;
const AT64_2: f64 = 1.42857142725034663711e-01lf;
const AT64_3: f64 = -1.11111104054623557880e-01lf;
const AT64_4: f64 = 9.09088713343650656196e-02lf;
const AT64_5: f64 = -7.69187620504482999495e-02lf;
const AT64_6: f64 = 6.66107313738753120669e-02lf;
const AT64_7: f64 = -5.83357013379057348645e-02lf;
const AT64_8: f64 = 4.97687799461593236017e-02lf;
const AT64_9: f64 = -3.65315727442169155270e-02lf;
const AT64_10: f64 = 1.62858201153657823623e-02lf;

// sin(x) = x + x^3 (S1 + z (S2 + z (S3 + z (S4 + z (S5 + z S6))))) (k_sin.c).
const S64_1: f64 = -1.66666666666666324348e-01lf;
const S64_2: f64 = 8.33333333332248946124e-03lf;
const S64_3: f64 = -1.98412698298579493134e-04lf;
const S64_4: f64 = 2.75573137070700676789e-06lf;
const S64_5: f64 = -2.50507602534068634195e-08lf;
const S64_6: f64 = 1.58969099521155010221e-10lf;

// cos(x) = 1 - z/2 + z^2 (C1 + z (C2 + ... + z C6)) (k_cos.c).
const C64_1: f64 = 4.16666666666666019037e-02lf;
const C64_2: f64 = -1.38888888888741095749e-03lf;
const C64_3: f64 = 2.48015872894767294178e-05lf;
const C64_4: f64 = -2.75573143513906633035e-07lf;
const C64_5: f64 = 2.08757232129817482790e-09lf;
const C64_6: f64 = -1.13596475577881948265e-11lf;

// atan(x) for 0 <= x <= 1, branch-free (as `atan_unit` in math.wgsl).
fn atan_unit64(ax: f64) -> f64 {
    let mid = ax >= 0.4375lf;
    let high = ax >= 0.6875lf;
    let num = select(ax, select(2.0lf * ax - 1.0lf, ax - 1.0lf, high), mid);
    let den = select(1.0lf, select(2.0lf + ax, ax + 1.0lf, high), mid);
    let y = num / den;
    let z = y * y;
    let w = z * z;
    let s1 = z * (AT64_0 + w * (AT64_2 + w * (AT64_4 + w * (AT64_6 + w * (AT64_8 + w * AT64_10)))));
    let s2 = w * (AT64_1 + w * (AT64_3 + w * (AT64_5 + w * (AT64_7 + w * AT64_9))));
    let hi = select(ATAN_HALF_HI_64, ATAN_ONE_HI_64, high);
    let lo = select(ATAN_HALF_LO_64, ATAN_ONE_LO_64, high);
    let reduced = hi - ((y * (s1 + s2) - lo) - y);
    let direct = y - y * (s1 + s2);
    return select(direct, reduced, mid);
}

// atan2(y, x) in [-pi, pi], branch-free: the octant restored from
// atan(min / max) with pi and pi/2 as hi + lo pairs. atan2(0, 0) = 0.
fn atan2_64(y: f64, x: f64) -> f64 {
    let ay = abs(y);
    let ax = abs(x);
    let steep = ay > ax;
    let neg = x < 0.0lf;
    let big = select(ax, ay, steep);
    let a = atan_unit64(select(ay, ax, steep) / select(big, 1.0lf, big == 0.0lf));
    let base_hi = select(select(0.0lf, PI_HI_64, neg), PIO2_HI_64, steep);
    let base_lo = select(select(0.0lf, PI_LO_64, neg), PIO2_LO_64, steep);
    // pi - a and pi/2 -+ a: (hi -+ a) + lo, as e_atan2.c.
    let r = (base_hi + select(a, -a, steep != neg)) + base_lo;
    return select(r, -r, y < 0.0lf);
}

// sin(x) for |x| <= pi/4 (k_sin.c with y = 0).
fn sin_kernel64(x: f64) -> f64 {
    let z = x * x;
    let v = z * x;
    let r = S64_2 + z * (S64_3 + z * (S64_4 + z * (S64_5 + z * S64_6)));
    return x + v * (S64_1 + z * r);
}

// sin(x) / x for |x| <= pi/4: the same polynomial with one power less.
fn sinc_kernel64(x: f64) -> f64 {
    let z = x * x;
    let r = S64_2 + z * (S64_3 + z * (S64_4 + z * (S64_5 + z * S64_6)));
    return 1.0lf + z * (S64_1 + z * r);
}

// cos(x) for |x| <= pi/4 (k_cos.c with y = 0).
fn cos_kernel64(x: f64) -> f64 {
    let z = x * x;
    let r = z * (C64_1 + z * (C64_2 + z * (C64_3 + z * (C64_4 + z * (C64_5 + z * C64_6)))));
    let hz = 0.5lf * z;
    let w = 1.0lf - hz;
    return w + (((1.0lf - w) - hz) + z * r);
}
