//! Counter-based random numbers shared by the CPU and GPU paths: Philox4x32-10
//! (Salmon, Moraes, Dror & Shaw 2011, "Parallel random numbers: as easy as 1,
//! 2, 3", SC'11; the Random123 library), its keying and counter layout, and the
//! conversions to uniforms and standard normals.
//!
//! Twin: `shaders/shared/rng.wgsl` (kept in sync with this file). Everything
//! here is written in 32-bit unsigned arithmetic that WGSL has (wrapping
//! `u32` multiply and add, xor, shifts); the one operation WGSL lacks, the high
//! word of a 32 x 32 -> 64-bit product, is given twice: [`mulhi`] (through
//! `u64`, the fast CPU path) and [`mulhi_limbs`] (16-bit limbs, exactly what
//! the shader does). Both give the same integers, so the CPU and the GPU draw
//! bit-identical Philox outputs and bit-identical uniforms; the normals go
//! through our own straight-line `ln`, `sin` and `cos` polynomials
//! ([`ln_positive`], [`cos_sin_turn`], written once here and once in WGSL)
//! and `sqrt`, so the two paths do the same operations; they agree to a few
//! ulp (a GPU may fuse a multiply and an add, and its division is 2.5 ulp).
//!
//! Layout of a draw:
//! - key = [`philox_key`]`(seed, filter)`: one key per (run seed, filter
//!   instance);
//! - counter = [`philox_counter`]`(particle, step, stream)`: one block of four
//!   32-bit words per particle, filter step and stream (propagation noise,
//!   resampling, jitter, ... each use their own stream number).
//!
//! Distinct counters under one key always give distinct outputs, since
//! Philox is a bijection of the counter for a fixed key.

#[cfg(target_arch = "x86_64")]
#[path = "rng_avx2.rs"]
mod avx2;

/// Philox4x32 round multiplier for words 0/1 (Random123 `PHILOX_M4x32_0`).
pub const PHILOX_M0: u32 = 0xD251_1F53;
/// Philox4x32 round multiplier for words 2/3 (Random123 `PHILOX_M4x32_1`).
pub const PHILOX_M1: u32 = 0xCD9E_8D57;
/// Weyl increment of key word 0 per round (golden ratio, `PHILOX_W32_0`).
pub const PHILOX_W0: u32 = 0x9E37_79B9;
/// Weyl increment of key word 1 per round (sqrt(3) - 1, `PHILOX_W32_1`).
pub const PHILOX_W1: u32 = 0xBB67_AE85;
/// Number of Philox rounds (the "-10" of Philox4x32-10).
pub const PHILOX_ROUNDS: u32 = 10;

/// 2^-23, the spacing of the uniforms from [`u32_to_unit_f32`].
const TWO_POW_M23: f32 = 1.0 / 8_388_608.0;

/// High 32 bits of the 64-bit product `a * b`, through `u64` (CPU path).
#[inline(always)]
pub fn mulhi(a: u32, b: u32) -> u32 {
    ((u64::from(a) * u64::from(b)) >> 32) as u32
}

/// High 32 bits of the 64-bit product `a * b` from 16-bit limbs, in `u32`
/// arithmetic only: the WGSL twin's algorithm, operation for operation.
///
/// With `a = ah * 2^16 + al` and `b = bh * 2^16 + bl`:
/// `a * b = ah*bh * 2^32 + (ah*bl + al*bh) * 2^16 + al*bl`. Each limb product
/// fits in 32 bits; the middle sum is carried through `mid` without overflow:
/// `mid = (al*bl >> 16) + lo16(ah*bl) + lo16(al*bh)` is below `3 * 2^16`.
#[inline(always)]
pub fn mulhi_limbs(a: u32, b: u32) -> u32 {
    let (al, ah) = (a & 0xFFFF, a >> 16);
    let (bl, bh) = (b & 0xFFFF, b >> 16);
    let ll = al * bl;
    let lh = al * bh;
    let hl = ah * bl;
    let hh = ah * bh;
    let mid = (ll >> 16) + (lh & 0xFFFF) + (hl & 0xFFFF);
    hh.wrapping_add(lh >> 16)
        .wrapping_add(hl >> 16)
        .wrapping_add(mid >> 16)
}

/// One Philox4x32 round (Random123 `_philox4x32round`), the high words from
/// `hi`: `(hi0, lo0) = M0 * c0`, `(hi1, lo1) = M1 * c2`,
/// output `[hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0]`.
#[inline(always)]
fn philox_round(c: [u32; 4], k: [u32; 2], hi: impl Fn(u32, u32) -> u32) -> [u32; 4] {
    let hi0 = hi(PHILOX_M0, c[0]);
    let lo0 = PHILOX_M0.wrapping_mul(c[0]);
    let hi1 = hi(PHILOX_M1, c[2]);
    let lo1 = PHILOX_M1.wrapping_mul(c[2]);
    [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0]
}

/// Ten rounds, the key bumped by (W0, W1) between rounds (nine bumps).
#[inline(always)]
fn philox_rounds(
    counter: [u32; 4],
    key: [u32; 2],
    hi: impl Fn(u32, u32) -> u32 + Copy,
) -> [u32; 4] {
    let mut c = counter;
    let mut k = key;
    for round in 0..PHILOX_ROUNDS {
        if round > 0 {
            k = [k[0].wrapping_add(PHILOX_W0), k[1].wrapping_add(PHILOX_W1)];
        }
        c = philox_round(c, k, hi);
    }
    c
}

/// Philox4x32-10 block function: four 32-bit words from a 128-bit counter and
/// a 64-bit key (Salmon et al. 2011; Random123 `philox4x32(ctr, key)` with
/// 10 rounds). Matches Random123's `kat_vectors`.
///
/// # Example
/// ```
/// use auvnav::rng::philox4x32_10;
/// assert_eq!(
///     philox4x32_10([0; 4], [0; 2]),
///     [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
/// );
/// ```
#[inline]
pub fn philox4x32_10(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    philox_rounds(counter, key, mulhi)
}

/// [`philox4x32_10`] with [`mulhi_limbs`]: the shader's exact arithmetic, for
/// tests that the limb path gives the same words. Slower on the CPU.
#[inline]
pub fn philox4x32_10_limbs(counter: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    philox_rounds(counter, key, mulhi_limbs)
}

/// The Philox key of one filter instance in one run:
/// `[seed & 0xFFFF_FFFF, (seed >> 32) ^ filter]`.
///
/// `seed` is the run's 64-bit seed, `filter` the filter's index in the run or
/// batch. For seeds below 2^32 the map (seed, filter) -> key is one-to-one;
/// above, two pairs whose high seed words differ by the xor of their filter
/// ids share a key (choose seeds below 2^32 for batched Monte Carlo runs).
#[inline]
pub fn philox_key(seed: u64, filter: u32) -> [u32; 2] {
    [seed as u32, ((seed >> 32) as u32) ^ filter]
}

/// The Philox counter of one draw: `[particle, step, stream, 0]`.
///
/// `particle` is the particle index (0-based), `step` the filter step (one per
/// propagation or measurement epoch, 2^32 steps = 497 days at 100 Hz),
/// `stream` the purpose of the draw (each purpose in one step uses its own
/// stream number). Word 3 is reserved and zero. The map is one-to-one, so no
/// two (particle, step, stream) triples share random numbers.
#[inline]
pub fn philox_counter(particle: u32, step: u32, stream: u32) -> [u32; 4] {
    [particle, step, stream, 0]
}

/// A uniform in the open interval (0, 1) from 32 random bits:
/// `((x >> 9) as f32 + 0.5) * 2^-23`.
///
/// Uses the top 23 bits; every step is exact in f32 (an integer below 2^23,
/// plus one half, times a power of two), so the WGSL twin
/// `(f32(x >> 9u) + 0.5) * 0x1p-23f` gives the same bits. The values are
/// `(k + 1/2) / 2^23` for k in 0..2^23: the smallest is 2^-24, the largest
/// 1 - 2^-24, never 0 (safe for `ln` in [`box_muller`]) and never 1, and
/// `u(x) + u(!x) == 1` exactly.
#[inline]
pub fn u32_to_unit_f32(x: u32) -> f32 {
    ((x >> 9) as f32 + 0.5) * TWO_POW_M23
}

/// `ln(2)` split for the exponent term of [`ln_positive`]: the high part
/// has 12 trailing zero bits, so `e * LN2_HI` is exact for `|e| < 2^12`
/// (fdlibm's `logf` constants).
const LN2_HI: f32 = 0.693_138_1; // 0x3f317180
/// The low part of `ln(2)`: `LN2_HI + LN2_LO = ln 2` to 7e-13.
const LN2_LO: f32 = 9.058_001e-6; // 0x3717f7d1

/// Natural logarithm of a positive normal f32 in straight-line f32
/// arithmetic (no table, no branch), the twin of `ln_positive` in
/// `shaders/shared/rng.wgsl`:
///
/// ```text
/// x = m 2^e, m in [1, 2)          (bit fields of x)
/// m > sqrt 2: m = m / 2, e = e + 1  (m in [1/sqrt 2, sqrt 2))
/// s = (m - 1) / (m + 1)             (|s| < 0.1716; m - 1 is exact)
/// ln m = 2 s (1 + s^2/3 + s^4/5 + s^6/7 + s^8/9)   (atanh series)
/// ln x = e LN2_HI + (e LN2_LO + ln m)
/// ```
///
/// The series' first omitted term is below `2 |s|^11 / 11 < 7e-10`, so the
/// error is a few f32 ulps (the rounding of the steps). Zero, negative,
/// subnormal and non-finite inputs are outside the domain (the uniforms of
/// [`u32_to_unit_f32`] are never there).
#[inline(always)]
pub fn ln_positive(x: f32) -> f32 {
    let bits = x.to_bits();
    let e0 = ((bits >> 23) & 0xff) as i32 - 127;
    let m0 = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let big = m0 > std::f32::consts::SQRT_2;
    let m = if big { 0.5 * m0 } else { m0 };
    let e = if big { e0 + 1 } else { e0 };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let poly = 1.0 + s2 * (0.333_333_34 + s2 * (0.2 + s2 * (0.142_857_15 + s2 * 0.111_111_11)));
    let ef = e as f32;
    ef * LN2_HI + (ef * LN2_LO + 2.0 * s * poly)
}

/// `(cos(2 pi u), sin(2 pi u))` for `u` in `[0, 1]` in straight-line f32
/// arithmetic, the twin of `cos_sin_turn` in `shaders/shared/rng.wgsl`.
///
/// The reduction is exact: `t = 4 u` (exact), quadrant `k = floor(t + 1/2)`,
/// `f = t - k` in `[-1/2, 1/2]` (exact, Sterbenz), `r = f pi/2` in
/// `[-pi/4, pi/4]`; then Taylor polynomials of `sin r` to `r^9` and `cos r`
/// to `r^10` (first omitted terms below 2e-9 and 2e-10), rotated by `k`
/// quarter turns. Error: a few f32 ulps.
#[inline(always)]
pub fn cos_sin_turn(u: f32) -> (f32, f32) {
    let t = 4.0 * u;
    // k = u32(t + 1/2) as WGSL converts it (clamped at 0; the same below
    // 2^30, far outside the domain). Rust's `as` casts saturate, which x86
    // cannot do on a vector; the clamped value is in range of i32, so the
    // plain truncating conversion is exact and vectorises.
    let y = (t + 0.5).max(0.0).min(1_073_741_824.0);
    // SAFETY: y is finite (max/min drop a NaN) and in [0, 2^30].
    let k = unsafe { y.to_int_unchecked::<i32>() };
    let f = t - k as f32;
    let r = f * std::f32::consts::FRAC_PI_2;
    let r2 = r * r;
    let sin_r = r
        * (1.0
            + r2 * (-0.166_666_67
                + r2 * (0.008_333_334 + r2 * (-0.000_198_412_7 + r2 * 2.755_731_9e-6))));
    let cos_r = 1.0
        + r2 * (-0.5
            + r2 * (0.041_666_668
                + r2 * (-0.001_388_888_9 + r2 * (2.480_158_8e-5 + r2 * -2.755_732e-7))));
    let q = k & 3;
    let (c, s) = if q & 1 == 1 {
        (sin_r, cos_r)
    } else {
        (cos_r, sin_r)
    };
    let c = if q == 1 || q == 2 { -c } else { c };
    let s = if q >= 2 { -s } else { s };
    (c, s)
}

/// Two independent standard normals from two uniforms in (0, 1) by the
/// Box-Muller transform (Box & Muller 1958), in this f32 order, which the
/// WGSL twin mirrors:
///
/// ```text
/// r          = sqrt(-2 ln(u1))        // ln by ln_positive
/// (c, s)     = cos_sin_turn(u2)       // angle 2 pi u2
/// (z0, z1)   = (r c, r s)
/// ```
///
/// `ln`, `cos` and `sin` are our own polynomials ([`ln_positive`],
/// [`cos_sin_turn`]), written once here and once in WGSL, not the platform's
/// libm or the GPU's built-ins: the CPU path vectorises them over particles,
/// and both paths do the same operations. For u1 from [`u32_to_unit_f32`],
/// `r <= sqrt(48 ln 2) = 5.77`, so |z| < 5.8 and both are always finite.
#[inline(always)]
pub fn box_muller(u1: f32, u2: f32) -> (f32, f32) {
    let r = (-2.0 * ln_positive(u1)).sqrt();
    let (c, s) = cos_sin_turn(u2);
    (r * c, r * s)
}

/// [`philox4x32_10`] on `L` counters at once, word-major (`ctr[w][l]` is
/// word `w` of lane `l`): the same rounds, written so the compiler
/// vectorises them over the lanes. Lane `l` equals
/// `philox4x32_10([ctr[0][l], .., ctr[3][l]], key)`.
#[inline(always)]
pub fn philox4x32_10_lanes<const L: usize>(ctr: [[u32; L]; 4], key: [u32; 2]) -> [[u32; L]; 4] {
    #[cfg(target_arch = "x86_64")]
    if L == 8 && std::arch::is_x86_feature_detected!("avx2") {
        let c8: [[u32; 8]; 4] = std::array::from_fn(|w| std::array::from_fn(|l| ctr[w][l]));
        // SAFETY: the CPU has AVX2 (checked above).
        let out = unsafe { avx2::philox8(&c8, key) };
        return std::array::from_fn(|w| std::array::from_fn(|l| out[w][l]));
    }
    philox4x32_10_lanes_generic(ctr, key)
}

/// The portable rounds of [`philox4x32_10_lanes`]. Not inlined: inlined,
/// the compiler hoists this fallback's first-round products out of the
/// callers' loops (they depend only on the counters) and computes them for
/// every block even where the AVX2 rounds are the ones that run.
#[inline(never)]
fn philox4x32_10_lanes_generic<const L: usize>(ctr: [[u32; L]; 4], key: [u32; 2]) -> [[u32; L]; 4] {
    let mut c = ctr;
    let mut k = key;
    for round in 0..PHILOX_ROUNDS {
        if round > 0 {
            k = [k[0].wrapping_add(PHILOX_W0), k[1].wrapping_add(PHILOX_W1)];
        }
        let mut out = [[0u32; L]; 4];
        for l in 0..L {
            let p0 = u64::from(PHILOX_M0) * u64::from(c[0][l]);
            let p1 = u64::from(PHILOX_M1) * u64::from(c[2][l]);
            out[0][l] = ((p1 >> 32) as u32) ^ c[1][l] ^ k[0];
            out[1][l] = p1 as u32;
            out[2][l] = ((p0 >> 32) as u32) ^ c[3][l] ^ k[1];
            out[3][l] = p0 as u32;
        }
        c = out;
    }
    c
}

/// The four Philox words of one draw: `philox4x32_10(philox_counter(particle,
/// step, stream), philox_key(seed, filter))`.
#[inline]
pub fn philox_words(seed: u64, filter: u32, particle: u32, step: u32, stream: u32) -> [u32; 4] {
    philox4x32_10(
        philox_counter(particle, step, stream),
        philox_key(seed, filter),
    )
}

/// Four uniforms in (0, 1) from one Philox call: [`u32_to_unit_f32`] of each
/// word of [`philox_words`], in word order.
#[inline(always)]
pub fn uniforms4(seed: u64, filter: u32, particle: u32, step: u32, stream: u32) -> [f32; 4] {
    philox_words(seed, filter, particle, step, stream).map(u32_to_unit_f32)
}

/// Four standard normals from one Philox call: with `u = uniforms4(..)`,
/// `(z0, z1) = box_muller(u[0], u[1])` and `(z2, z3) = box_muller(u[2], u[3])`.
#[inline(always)]
pub fn normals4(seed: u64, filter: u32, particle: u32, step: u32, stream: u32) -> [f32; 4] {
    let u = uniforms4(seed, filter, particle, step, stream);
    let (z0, z1) = box_muller(u[0], u[1]);
    let (z2, z3) = box_muller(u[2], u[3]);
    [z0, z1, z2, z3]
}

/// Standard normals of `L` consecutive particles `first..first + L` for one
/// `(step, stream)` under the key of `(seed, filter)`, lane-major by word
/// (`z[w][l]`): `K` Box-Muller pairs of the Philox words `(0, 1)`, then
/// `(2, 3)`. With `K = 2`, lane `l` is [`normals4`] of particle
/// `first + l`; with `K = 1` only `z[0]` and `z[1]` are drawn (the rest is
/// zero), as `box_muller(u[0], u[1])` of [`uniforms4`]. Vectorised over the
/// lanes ([`philox4x32_10_lanes`]; the polynomial `ln`, `cos`, `sin`).
#[inline(always)]
pub fn normals4_lanes<const L: usize, const K: usize>(
    seed: u64,
    filter: u32,
    first: u32,
    step: u32,
    stream: u32,
) -> [[f32; L]; 4] {
    let mut particles = [0u32; L];
    for (l, p) in particles.iter_mut().enumerate() {
        *p = first.wrapping_add(l as u32);
    }
    normals4_at::<L, K>(seed, filter, particles, step, stream)
}

/// [`normals4_lanes`] for any `L` particle indices (lane `l` draws for
/// particle `particles[l]`).
#[inline(always)]
pub fn normals4_at<const L: usize, const K: usize>(
    seed: u64,
    filter: u32,
    particles: [u32; L],
    step: u32,
    stream: u32,
) -> [[f32; L]; 4] {
    let w = words4_at(seed, filter, particles, step, stream);
    let mut z = [[0.0f32; L]; 4];
    for pair in 0..K.min(2) {
        for l in 0..L {
            let (a, b) = box_muller(
                u32_to_unit_f32(w[2 * pair][l]),
                u32_to_unit_f32(w[2 * pair + 1][l]),
            );
            z[2 * pair][l] = a;
            z[2 * pair + 1][l] = b;
        }
    }
    z
}

/// The Philox words ([`philox_words`]) of `L` particle indices at once,
/// word-major (`w[k][l]` is word `k` of particle `particles[l]`).
#[inline(always)]
pub fn words4_at<const L: usize>(
    seed: u64,
    filter: u32,
    particles: [u32; L],
    step: u32,
    stream: u32,
) -> [[u32; L]; 4] {
    let mut ctr = [[0u32; L]; 4];
    for l in 0..L {
        ctr[0][l] = particles[l];
        ctr[1][l] = step;
        ctr[2][l] = stream;
    }
    philox4x32_10_lanes(ctr, philox_key(seed, filter))
}
