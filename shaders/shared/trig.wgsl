// Straight-line atan2 and asin (backend::cpu::trig, kept in sync with that
// file, operation for operation): + - * / and selects only (sqrt only for
// |s| > 1/2 in asin), so the compass weight's roll and pitch are the CPU's
// bits; WGSL's atan2/asin are a few hundred ulp off on some drivers.

const TRIG_TAN_PI_8: f32 = 0.41421357f;
const TRIG_FRAC_PI_4: f32 = 0.7853982f;
const TRIG_FRAC_PI_2: f32 = 1.5707964f;
const TRIG_PI: f32 = 3.1415927f;

// atan(t) for |t| <= tan(pi/8) (trig::atan_poly).
fn trig_atan_poly(t: f32) -> f32 {
    let z = t * t;
    var p = -0.05263158f * z + 0.05882353f;
    p = p * z - 0.06666667f;
    p = p * z + 0.07692308f;
    p = p * z - 0.09090909f;
    p = p * z + 0.11111111f;
    p = p * z - 0.14285715f;
    p = p * z + 0.2f;
    p = p * z - 0.33333334f;
    return t + t * (z * p);
}

// atan(t) for 0 <= t <= 1 (trig::atan_unit).
fn trig_atan_unit(t: f32) -> f32 {
    let big = t > TRIG_TAN_PI_8;
    let u = select(t, (t - 1.0) / (t + 1.0), big);
    let r = trig_atan_poly(u);
    return select(r, TRIG_FRAC_PI_4 + r, big);
}

// atan2(y, x) in [-pi, pi] (trig::atan2_f32).
fn atan2_f32(y: f32, x: f32) -> f32 {
    let a = abs(y);
    let b = abs(x);
    let swap = a > b;
    let mn = select(a, b, swap);
    let mx = select(b, a, swap);
    let t = select(mn / mx, 0.0, mx == 0.0);
    var r = trig_atan_unit(t);
    r = select(r, TRIG_FRAC_PI_2 - r, swap);
    r = select(r, TRIG_PI - r, x < 0.0);
    return select(r, -r, y < 0.0);
}

// asin(s) for |s| <= 1/2 (trig::asin_poly).
fn trig_asin_poly(s: f32) -> f32 {
    let z = s * s;
    var p = 0.007312526f * z + 0.008390336f;
    p = p * z + 0.00976161f;
    p = p * z + 0.011551801f;
    p = p * z + 0.013964844f;
    p = p * z + 0.017352764f;
    p = p * z + 0.022372159f;
    p = p * z + 0.030381944f;
    p = p * z + 0.044642857f;
    p = p * z + 0.075f;
    p = p * z + 0.16666667f;
    return s + s * (z * p);
}

// asin(s) for s in [-1, 1] (trig::asin_f32).
fn asin_f32(s: f32) -> f32 {
    let a = abs(s);
    var r: f32;
    if a <= 0.5 {
        r = trig_asin_poly(a);
    } else {
        r = TRIG_FRAC_PI_2 - 2.0 * trig_asin_poly(sqrt((1.0 - a) * 0.5));
    }
    return select(r, -r, s < 0.0);
}
