//! Statistical checks of the uniforms and normals drawn from Philox4x32-10.
//!
//! Each bound is stated with its two-sided false-alarm probability for a
//! sound generator; the draws use a fixed key, so each test is deterministic
//! and the probability is over the choice of seed. Moment bounds are 4.5
//! standard errors (normal approximation, two-sided p = 6.8e-6 each); with
//! the 13 moment, tail and correlation checks in this file the family-wise (Bonferroni)
//! false-alarm probability is below 1e-4.

use auvnav::rng::{box_muller, normals4, u32_to_unit_f32, uniforms4};
use proptest::prelude::*;

const SEED: u64 = 0x5EED_0000_1234;
const FILTER: u32 = 1;
const STREAM: u32 = 4;
/// 25_000 Philox calls x 4 words = 100_000 draws.
const CALLS: u32 = 25_000;
const K_SE: f64 = 4.5;

fn uniforms() -> Vec<f64> {
    (0..CALLS)
        .flat_map(|p| uniforms4(SEED, FILTER, p, 3, STREAM))
        .map(f64::from)
        .collect()
}

fn normals() -> Vec<f64> {
    (0..CALLS)
        .flat_map(|p| normals4(SEED, FILTER, p, 3, STREAM))
        .map(f64::from)
        .collect()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Central moment of order k about `m`.
fn moment(x: &[f64], m: f64, k: i32) -> f64 {
    x.iter().map(|v| (v - m).powi(k)).sum::<f64>() / x.len() as f64
}

#[test]
fn unit_conversion_is_open_exact_and_symmetric() {
    assert_eq!(u32_to_unit_f32(0), 2f32.powi(-24));
    assert_eq!(u32_to_unit_f32(u32::MAX), 1.0 - 2f32.powi(-24));
    assert_eq!(u32_to_unit_f32(0x8000_0000), 0.5 + 2f32.powi(-24));
    // 511 low bits are dropped: same value across a 512-block.
    assert_eq!(u32_to_unit_f32(512 * 77), u32_to_unit_f32(512 * 77 + 511));
}

proptest! {
    #[test]
    fn unit_uniform_in_open_interval(x in any::<u32>()) {
        let u = u32_to_unit_f32(x);
        prop_assert!(u > 0.0 && u < 1.0);
        // Exact: (k + 1/2) / 2^23 with k the top 23 bits.
        prop_assert_eq!(f64::from(u), ((x >> 9) as f64 + 0.5) / 8_388_608.0);
        // u(x) + u(!x) == 1 exactly.
        prop_assert_eq!(u + u32_to_unit_f32(!x), 1.0);
    }

    #[test]
    fn box_muller_is_finite_and_bounded(x1 in any::<u32>(), x2 in any::<u32>()) {
        let (z0, z1) = box_muller(u32_to_unit_f32(x1), u32_to_unit_f32(x2));
        prop_assert!(z0.is_finite() && z1.is_finite());
        // r = sqrt(-2 ln u1) <= sqrt(48 ln 2) = 5.768 for u1 >= 2^-24.
        prop_assert!(z0.hypot(z1) <= 5.77);
    }
}

#[test]
fn box_muller_extremes_and_known_values() {
    let (z0, z1) = box_muller(u32_to_unit_f32(0), u32_to_unit_f32(0));
    assert!(z0.is_finite() && z1.is_finite());
    // u2 = 1/2 -> angle pi: (-r, 0) with r = sqrt(-2 ln u1), exactly (the
    // quarter-turn reduction leaves r = 0 for the polynomials).
    let u1 = 0.25f32;
    let r = (-2.0 * 0.25f64.ln()).sqrt();
    let (a, b) = box_muller(u1, 0.5);
    assert!((f64::from(a) + r).abs() < 1e-6 * r, "{a}");
    assert_eq!(b, 0.0);
    // u2 = 3/4 -> angle 3 pi / 2: (0, -r).
    let (a, b) = box_muller(u1, 0.75);
    assert!(
        a.abs() < 1e-6 && (f64::from(b) + r).abs() < 1e-6 * r,
        "{a} {b}"
    );
    // u2 = 1/8 -> angle pi / 4: (r, r) / sqrt 2.
    let (a, b) = box_muller(u1, 0.125);
    let h = r / 2f64.sqrt();
    assert!((f64::from(a) - h).abs() < 1e-6 * r && (f64::from(b) - h).abs() < 1e-6 * r);
}

/// `ln_positive` and `cos_sin_turn` (the polynomial `ln`, `cos` and `sin`
/// shared with the shaders) against f64 libm over a dense grid: within 3
/// f32 ulps of the true value (relative to the value for `ln`, to 1 for
/// `cos`/`sin`, whose arguments are exact turns).
#[test]
fn polynomial_ln_and_turn_match_libm() {
    use auvnav::rng::{cos_sin_turn, ln_positive};
    let eps = f64::from(f32::EPSILON);
    let mut worst_ln = 0.0f64;
    let mut worst_cs = 0.0f64;
    for k in 0..(1u32 << 20) {
        let u = u32_to_unit_f32(k << 12 | 0x5a5);
        let ln = f64::from(ln_positive(u));
        let want = f64::from(u).ln();
        worst_ln = worst_ln.max((ln - want).abs() / want.abs().max(1e-30));
        let (c, s) = cos_sin_turn(u);
        let ang = 2.0 * std::f64::consts::PI * f64::from(u);
        worst_cs = worst_cs.max((f64::from(c) - ang.cos()).abs());
        worst_cs = worst_cs.max((f64::from(s) - ang.sin()).abs());
    }
    for &x in &[1.0f32, 2.0, 0.5, 1e-30, 3.4e38, 1.000_000_1, 0.999_999_94] {
        let ln = f64::from(ln_positive(x));
        let want = f64::from(x).ln();
        assert!(
            (ln - want).abs() <= 3.0 * eps * want.abs().max(eps),
            "ln {x}: {ln} vs {want}"
        );
    }
    eprintln!(
        "ln: worst {:.2} ulp rel; cos/sin: worst {:.2} ulp",
        worst_ln / eps,
        worst_cs / eps
    );
    assert!(worst_ln <= 3.0 * eps, "ln worst {worst_ln}");
    assert!(worst_cs <= 3.0 * eps, "cos/sin worst {worst_cs}");
}

#[test]
fn uniform_mean_and_variance() {
    let u = uniforms();
    let n = u.len() as f64;
    let m = mean(&u);
    // Var(U) = 1/12 -> s.e. of the mean sqrt(1/(12 n)).
    let se_mean = (1.0 / 12.0 / n).sqrt();
    assert!((m - 0.5).abs() < K_SE * se_mean, "mean {m}");
    // Var((U - 1/2)^2) = 1/80 - 1/144 = 1/180.
    let v = moment(&u, 0.5, 2);
    let se_var = (1.0 / 180.0 / n).sqrt();
    assert!((v - 1.0 / 12.0).abs() < K_SE * se_var, "variance {v}");
}

/// Wilson-Hilferty quantile of chi-square with `df` degrees of freedom at
/// standard-normal quantile `z`.
fn chi2_quantile(df: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * df);
    df * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn uniform_chi_square_on_100_bins() {
    let u = uniforms();
    let bins = 100usize;
    let mut counts = vec![0u64; bins];
    for &x in &u {
        counts[((x * bins as f64) as usize).min(bins - 1)] += 1;
    }
    let expected = u.len() as f64 / bins as f64;
    let chi2: f64 = counts
        .iter()
        .map(|&c| (c as f64 - expected).powi(2) / expected)
        .sum();
    // 99 degrees of freedom; z = 4.753 is the 1 - 1e-6 normal quantile, so
    // each tail has false-alarm probability 1e-6 (two-sided 2e-6):
    // about 45.6 < chi2 < 181.1. A too-good fit fails as well.
    let lo = chi2_quantile(99.0, -4.753);
    let hi = chi2_quantile(99.0, 4.753);
    assert!(chi2 > lo && chi2 < hi, "chi2 {chi2} outside ({lo}, {hi})");
}

#[test]
fn normal_moments() {
    let z = normals();
    let n = z.len() as f64;
    let m = mean(&z);
    assert!(m.abs() < K_SE / n.sqrt(), "mean {m}");
    let m2 = moment(&z, 0.0, 2);
    // Var(Z^2) = 2.
    assert!((m2 - 1.0).abs() < K_SE * (2.0 / n).sqrt(), "variance {m2}");
    let skew = moment(&z, m, 3) / moment(&z, m, 2).powf(1.5);
    // Sample skewness s.e. sqrt(6/n), kurtosis s.e. sqrt(24/n).
    assert!(skew.abs() < K_SE * (6.0 / n).sqrt(), "skewness {skew}");
    let kurt = moment(&z, m, 4) / moment(&z, m, 2).powi(2);
    assert!(
        (kurt - 3.0).abs() < K_SE * (24.0 / n).sqrt(),
        "kurtosis {kurt}"
    );
}

#[test]
fn normal_tail_mass_and_pair_independence() {
    let z = normals();
    let n = z.len() as f64;
    // P(|Z| > 2) = 0.0455003, P(|Z| > 3) = 0.0026998 (binomial s.e.).
    for (t, p) in [(2.0, 0.045_500_26), (3.0, 0.002_699_80)] {
        let k = z.iter().filter(|v| v.abs() > t).count() as f64;
        let se = (n * p * (1.0 - p)).sqrt();
        assert!((k - n * p).abs() < K_SE * se, "|Z| > {t}: {k} of {n}");
    }
    // z0 and z1 share u1 (same radius) but are uncorrelated; so are z1, z2
    // from different uniform pairs. Correlation s.e. 1/sqrt(pairs).
    let pairs = (n / 4.0).sqrt();
    for (a, b) in [(0, 1), (1, 2), (0, 3)] {
        let r: f64 = z.chunks(4).map(|c| c[a] * c[b]).sum::<f64>() / (n / 4.0);
        assert!(r.abs() < K_SE / pairs, "corr(z{a}, z{b}) = {r}");
    }
    // The radius: z0^2 + z1^2 = r^2 = -2 ln u1 is exponential with mean 2.
    let r2 = z.chunks(4).map(|c| c[0] * c[0] + c[1] * c[1]).sum::<f64>() / (n / 4.0);
    // Var(r^2) = Var(Exp(mean 2)) = 4.
    assert!((r2 - 2.0).abs() < K_SE * 2.0 / pairs, "E[r^2] = {r2}");
}
