//! Twin of `shaders/shared/expfix.wgsl`: `exp(d)` for `d <= 0` in integer
//! arithmetic, so the CPU and every GPU give the same shifted weights bit for
//! bit. [`exp_nonpositive`] is the shader's function for one value;
//! [`exp_shifted`] applies it to a slice eight lanes at a time, the same
//! integer operations with the shader's early returns done as selects (so it
//! vectorises), and gives the same bits.

/// [`exp_nonpositive`] gives 0 at and below this argument.
pub const EXP_FLOOR: f32 = -104.0;

const EXPFIX_LOG2E_31: u32 = 3_098_164_009; // round(log2(e) 2^31)
const EXPFIX_LN2_32: u32 = 2_977_044_472; // round(ln(2) 2^32)
const EXPFIX_SIXTH_32: u32 = 715_827_883; // round(2^32 / 6)

/// `T[j] = round(2^(31 - j / 64))`, the table of `shaders/shared/expfix.wgsl`.
pub const EXPFIX_TABLE: [u32; 64] = [
    2147483648, 2124350982, 2101467502, 2078830522, 2056437387, 2034285470, 2012372174, 1990694927,
    1969251188, 1948038440, 1927054196, 1906295993, 1885761398, 1865448001, 1845353420, 1825475297,
    1805811301, 1786359126, 1767116489, 1748081133, 1729250827, 1710623359, 1692196547, 1673968228,
    1655936265, 1638098541, 1620452965, 1602997467, 1585730000, 1568648537, 1551751076, 1535035634,
    1518500250, 1502142985, 1485961921, 1469955159, 1454120821, 1438457051, 1422962010, 1407633882,
    1392470869, 1377471191, 1362633090, 1347954824, 1333434672, 1319070932, 1304861917, 1290805962,
    1276901417, 1263146652, 1249540052, 1236080024, 1222764986, 1209593378, 1196563654, 1183674286,
    1170923762, 1158310587, 1145833280, 1133490379, 1121280436, 1109202018, 1097253708, 1085434106,
];

#[inline(always)]
fn mulhi(a: u32, b: u32) -> u32 {
    crate::rng::mulhi(a, b)
}

/// `exp(d)` for `d <= 0` in integer arithmetic only, the twin of
/// `shaders/shared/expfix.wgsl` (kept in sync with it), so the CPU and every
/// GPU give the same bits (WGSL's `exp` is accurate only to a few ulp and
/// varies between drivers). With `D = trunc(-d 2^24)` and
/// `P = D round(log2(e) 2^31)` (64 bits), `-d log2(e) = k + x`,
/// `2^-x = T[x >> 25] (1 - a + a^2/2 - a^3/6)` on the last 25 bits of `x`,
/// and the result `2^-x 2^-k` is rounded to 24 bits. About 1.5 ulp from the
/// exact `exp`; 0 below 2^-126 (`d < -87.3`) and for `d <= -104` or NaN;
/// positive `d` count as 0 (result 1).
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN must take the zero branch
pub fn exp_nonpositive(d: f32) -> f32 {
    if !(d > EXP_FLOOR) {
        return 0.0;
    }
    let big = ((-d).max(0.0) * 16_777_216.0) as u32;
    let hi = mulhi(big, EXPFIX_LOG2E_31);
    let lo = big.wrapping_mul(EXPFIX_LOG2E_31);
    let k = hi >> 23;
    if k >= 126 {
        return 0.0;
    }
    let frac = ((hi & 0x7F_FFFF) << 8) | (lo >> 24);
    let xl = frac & 0x1FF_FFFF;
    let a38 = mulhi(xl << 7, EXPFIX_LN2_32);
    let sq = mulhi(a38, a38);
    let cube = mulhi(sq, a38);
    let p = 0x8000_0000u32 - (a38 >> 7) + (sq >> 14) - mulhi(cube >> 19, EXPFIX_SIXTH_32);
    let t31 = mulhi(EXPFIX_TABLE[(frac >> 25) as usize], p) << 1;
    let r = (t31 + 64) >> 7;
    if r >= 0x100_0000 {
        return f32::from_bits((127 - k) << 23);
    }
    f32::from_bits(((126 - k) << 23) | (r & 0x7F_FFFF))
}

/// [`exp_nonpositive`] of `L` values at once: the same integer operations,
/// every lane computed to the end and the shader's early returns (NaN,
/// `d <= EXP_FLOOR`, `k >= 126`) applied as selects at the end, so the
/// compiler vectorises it (wrapping arithmetic where a discarded lane may
/// overflow; the kept lanes never do). Lane `l` is
/// `exp_nonpositive(d[l])`, bit for bit (tested).
#[inline(always)]
#[allow(clippy::neg_cmp_op_on_partial_ord)] // NaN must take the zero branch
pub fn exp_nonpositive_lanes<const L: usize>(d: [f32; L]) -> [f32; L] {
    let mut out = [0.0f32; L];
    for l in 0..L {
        let ok = d[l] > EXP_FLOOR;
        let dl = if ok { d[l] } else { 0.0 };
        // in [0, 104 * 2^24], inside i32: the truncation `as u32` does
        // SAFETY: finite (max drops the NaN, which `ok` has zeroed anyway)
        // and in range of i32.
        let y = (-dl).max(0.0) * 16_777_216.0;
        let big = unsafe { y.to_int_unchecked::<i32>() } as u32;
        let hi = mulhi(big, EXPFIX_LOG2E_31);
        let lo = big.wrapping_mul(EXPFIX_LOG2E_31);
        let k = hi >> 23;
        let frac = ((hi & 0x7F_FFFF) << 8) | (lo >> 24);
        let xl = frac & 0x1FF_FFFF;
        let a38 = mulhi(xl << 7, EXPFIX_LN2_32);
        let sq = mulhi(a38, a38);
        let cube = mulhi(sq, a38);
        let p = 0x8000_0000u32
            .wrapping_sub(a38 >> 7)
            .wrapping_add(sq >> 14)
            .wrapping_sub(mulhi(cube >> 19, EXPFIX_SIXTH_32));
        // frac < 2^31, so the index is below 64 (the mask only tells the
        // compiler so)
        let t31 = mulhi(EXPFIX_TABLE[((frac >> 25) & 63) as usize], p) << 1;
        let r = t31.wrapping_add(64) >> 7;
        let carry = f32::from_bits(127u32.wrapping_sub(k) << 23);
        let plain = f32::from_bits((126u32.wrapping_sub(k) << 23) | (r & 0x7F_FFFF));
        let v = if r >= 0x100_0000 { carry } else { plain };
        out[l] = if ok && k < 126 { v } else { 0.0 };
    }
    out
}

/// Lanes of [`exp_shifted`].
const LANES: usize = 8;

#[inline(always)]
fn exp_shifted_body(src: &[f32], shift: f32, dst: &mut [f32]) {
    let mut s = src.chunks_exact(LANES);
    let mut o = dst.chunks_exact_mut(LANES);
    for (sc, oc) in (&mut s).zip(&mut o) {
        let mut d = [0.0f32; LANES];
        for l in 0..LANES {
            d[l] = sc[l] - shift;
        }
        oc.copy_from_slice(&exp_nonpositive_lanes(d));
    }
    for (x, &v) in o.into_remainder().iter_mut().zip(s.remainder()) {
        *x = exp_nonpositive(v - shift);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// [`exp_shifted_body`] compiled for AVX2 (integer and exact f32
/// operations only: the same bits).
unsafe fn exp_shifted_avx2(src: &[f32], shift: f32, dst: &mut [f32]) {
    exp_shifted_body(src, shift, dst)
}

/// `dst[i] = exp_nonpositive(src[i] - shift)` for `i < min(len)`: the
/// shifted weights of a normalisation, eight lanes at a time (AVX2 where the
/// CPU has it). NaN gives 0, as in [`exp_nonpositive`].
pub fn exp_shifted(src: &[f32], shift: f32, dst: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked above).
        unsafe { exp_shifted_avx2(src, shift, dst) };
        return;
    }
    exp_shifted_body(src, shift, dst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_exp_is_within_two_ulp_and_monotone() {
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-0.0), 1.0);
        assert_eq!(exp_nonpositive(f32::NAN), 0.0);
        assert_eq!(exp_nonpositive(-104.0), 0.0);
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), 0.0);
        for (j, &t) in EXPFIX_TABLE.iter().enumerate() {
            assert_eq!(
                f64::from(t),
                (2f64.powf(31.0 - j as f64 / 64.0)).round(),
                "T[{j}]"
            );
        }
        let mut worst = 0u32;
        let mut prev = 1.0f32;
        // Every f32 in [-87, 0] with a stride of 97 ulps, in decreasing order.
        let mut bits = 0u32;
        while f32::from_bits(bits | 0x8000_0000) >= -87.0 {
            let d = -f32::from_bits(bits);
            let got = exp_nonpositive(d);
            let want = (f64::from(d)).exp() as f32;
            worst = worst.max(got.to_bits().abs_diff(want.to_bits()));
            assert!(got <= prev, "not monotone at {d}");
            prev = got;
            bits += 97;
        }
        assert!(worst <= 2, "{worst} ulp from exp");
    }

    #[test]
    fn the_wgsl_twin_has_the_same_table() {
        let wgsl = include_str!("../../../shaders/shared/expfix.wgsl");
        let start = wgsl.find("array<u32, 64>(").expect("table") + 15;
        let body = &wgsl[start..start + wgsl[start..].find(')').expect("end")];
        let values: Vec<u32> = body
            .split(',')
            .filter_map(|v| v.trim().trim_end_matches('u').parse().ok())
            .collect();
        assert_eq!(values, EXPFIX_TABLE.to_vec());
        for c in ["3098164009u", "2977044472u", "715827883u", "-104.0"] {
            assert!(wgsl.contains(c), "{c} in expfix.wgsl");
        }
    }

    #[test]
    fn the_lanes_give_the_scalar_bits() {
        // every edge of the scalar function, then a sweep of f32 bit patterns
        // over [-110, 0] and some positive and non-finite values
        let mut d = vec![
            0.0,
            -0.0,
            1.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -104.0,
            -103.999_99,
            -87.33,
            -87.34,
            -87.336_54,
            -1e-30,
            -f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
        ];
        let mut bits = 0u32;
        while f32::from_bits(bits) <= 110.0 {
            d.push(-f32::from_bits(bits));
            bits += 4099;
        }
        let mut out = vec![0.0f32; d.len()];
        exp_shifted(&d, 0.0, &mut out);
        for (x, o) in d.iter().zip(&out) {
            assert_eq!(o.to_bits(), exp_nonpositive(*x).to_bits(), "d = {x}");
        }
        let shifted: Vec<f32> = d.iter().map(|x| x + 3.5).collect();
        let mut again = vec![0.0f32; d.len()];
        exp_shifted(&shifted, 3.5, &mut again);
        for ((x, o), s) in d.iter().zip(&again).zip(&shifted) {
            assert_eq!(o.to_bits(), exp_nonpositive(s - 3.5).to_bits(), "d = {x}");
        }
    }
}
