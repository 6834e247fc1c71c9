//! Straight-line f32 `atan2` and `asin` (twin of `shaders/shared/trig.wgsl`,
//! kept in sync with it, operation for operation), for the compass weight's
//! roll and pitch (26): WGSL's `atan2`/`asin` are accurate only to a few
//! hundred ulp on some drivers (lavapipe: 1e-3 in a compass log-likelihood
//! with a 0.002 rad tilt sigma), and their errors moved the resampling's
//! ancestors. Written with `+ - * /` and `select`s only (no `sqrt` below
//! |s| = 1/2, no fused multiply-add), so the CPU and a GPU with IEEE
//! division give the same bits; about 1 ulp from the exact functions.
//!
//! - `atan(t)`, `0 <= t <= 1`: `t > tan(pi/8)` maps to `pi/4 + atan((t-1)/(t+1))`,
//!   then the Taylor series to `t^19` on `|t| <= tan(pi/8)` (truncation
//!   below 1e-9);
//! - `atan2(y, x)`: `atan(min/max)` of the magnitudes, reflected to the
//!   octant (`pi/2 - r`, `pi - r`, the sign of `y`); `atan2(0, 0) = 0`;
//! - `asin(s)`: the Taylor series to `s^23` for `|s| <= 1/2` (truncation
//!   below 2e-9), `pi/2 - 2 asin(sqrt((1 - |s|)/2))` above, signed.

/// `tan(pi/8)`.
const TAN_PI_8: f32 = 0.414_213_57;
/// `pi/4`, `pi/2`, `pi` rounded to f32.
const FRAC_PI_4: f32 = std::f32::consts::FRAC_PI_4;
const FRAC_PI_2: f32 = std::f32::consts::FRAC_PI_2;
const PI: f32 = std::f32::consts::PI;

/// `atan(t)` for `|t| <= tan(pi/8)`: `t (1 + t^2 (-1/3 + t^2 (1/5 ...)))`.
#[inline(always)]
fn atan_poly(t: f32) -> f32 {
    let z = t * t;
    let p = -0.052_631_58 * z + 0.058_823_53;
    let p = p * z - 0.066_666_67;
    let p = p * z + 0.076_923_08;
    let p = p * z - 0.090_909_09;
    let p = p * z + 0.111_111_11;
    let p = p * z - 0.142_857_15;
    let p = p * z + 0.2;
    let p = p * z - 0.333_333_34;
    t + t * (z * p)
}

/// `atan(t)` for `0 <= t <= 1`.
#[inline(always)]
fn atan_unit(t: f32) -> f32 {
    let big = t > TAN_PI_8;
    let u = if big { (t - 1.0) / (t + 1.0) } else { t };
    let r = atan_poly(u);
    if big {
        FRAC_PI_4 + r
    } else {
        r
    }
}

/// `atan2(y, x)` in `[-pi, pi]` (see the module docs); NaN in, NaN out.
#[inline(always)]
pub fn atan2_f32(y: f32, x: f32) -> f32 {
    let (a, b) = (y.abs(), x.abs());
    let swap = a > b;
    let (mn, mx) = if swap { (b, a) } else { (a, b) };
    let t = if mx == 0.0 { 0.0 } else { mn / mx };
    let r = atan_unit(t);
    let r = if swap { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// `asin(s)` for `|s| <= 1/2`: `s (1 + s^2 (1/6 + s^2 (3/40 ...)))`, the
/// coefficients `(2k)! / (4^k (k!)^2 (2k + 1))` to `k = 11`.
#[inline(always)]
fn asin_poly(s: f32) -> f32 {
    let z = s * s;
    let p = 0.007_312_526 * z + 0.008_390_336;
    let p = p * z + 0.009_761_61;
    let p = p * z + 0.011_551_801;
    let p = p * z + 0.013_964_844;
    let p = p * z + 0.017_352_764;
    let p = p * z + 0.022_372_159;
    let p = p * z + 0.030_381_944;
    let p = p * z + 0.044_642_857;
    let p = p * z + 0.075;
    let p = p * z + 0.166_666_67;
    s + s * (z * p)
}

/// `asin(s)` for `s` in `[-1, 1]` (see the module docs); NaN outside.
#[inline(always)]
pub fn asin_f32(s: f32) -> f32 {
    let a = s.abs();
    let r = if a <= 0.5 {
        asin_poly(a)
    } else {
        FRAC_PI_2 - 2.0 * asin_poly(((1.0 - a) * 0.5).sqrt())
    };
    if s < 0.0 {
        -r
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within 4e-7 rad (about 3 ulp of pi) of the f64 functions over a grid
    /// of both arguments / of [-1, 1], relative 3e-7 near zero; exact at 0.
    #[test]
    fn atan2_and_asin_follow_the_f64_functions() {
        let mut worst = (0.0f64, 0.0f64);
        for i in -300..=300 {
            for j in -300..=300 {
                let (y, x) = (i as f32 * 0.013_7, j as f32 * 0.011_3);
                let e = f64::from(y).atan2(f64::from(x));
                let d = (f64::from(atan2_f32(y, x)) - e).abs();
                worst.0 = worst.0.max(d / e.abs().max(1.0));
            }
        }
        for k in -20000..=20000 {
            let s = k as f32 / 20000.0;
            let e = f64::from(s).asin();
            let d = (f64::from(asin_f32(s)) - e).abs();
            worst.1 = worst.1.max(d / e.abs().max(1e-30));
        }
        assert!(worst.0 < 1.5e-7, "atan2: {}", worst.0);
        assert!(worst.1 < 3e-7, "asin: {}", worst.1);
        assert_eq!(atan2_f32(0.0, 0.0), 0.0);
        assert_eq!(asin_f32(0.0), 0.0);
        assert!(atan2_f32(f32::NAN, 1.0).is_nan() && asin_f32(1.5).is_nan());
    }
}
