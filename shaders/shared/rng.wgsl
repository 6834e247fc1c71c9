// Philox4x32-10 counter-based random numbers, uniforms and Box-Muller normals.
// Twin: src/rng.rs (kept in sync with that file, operation for operation).
// WGSL has no u64, so the high word of a 32 x 32 bit product is built from
// 16-bit limbs exactly as `rng::mulhi_limbs` does; the integers are then
// bit-identical to the CPU's. Normals go through our own ln/cos/sin
// polynomials (the same operations as the CPU's) and sqrt.
// segment_key reads the dispatch's KernelParams (layout).
//#import layout

const PHILOX_M0: u32 = 0xD2511F53u;
const PHILOX_M1: u32 = 0xCD9E8D57u;
const PHILOX_W0: u32 = 0x9E3779B9u;
const PHILOX_W1: u32 = 0xBB67AE85u;
const PHILOX_ROUNDS: u32 = 10u;

// High 32 bits of a * b from 16-bit limbs (rng::mulhi_limbs).
fn mulhi(a: u32, b: u32) -> u32 {
    let al = a & 0xFFFFu;
    let ah = a >> 16u;
    let bl = b & 0xFFFFu;
    let bh = b >> 16u;
    let ll = al * bl;
    let lh = al * bh;
    let hl = ah * bl;
    let hh = ah * bh;
    let mid = (ll >> 16u) + (lh & 0xFFFFu) + (hl & 0xFFFFu);
    return hh + (lh >> 16u) + (hl >> 16u) + (mid >> 16u);
}

// One round (rng::philox_round).
fn philox_round(c: vec4<u32>, k: vec2<u32>) -> vec4<u32> {
    let hi0 = mulhi(PHILOX_M0, c.x);
    let lo0 = PHILOX_M0 * c.x;
    let hi1 = mulhi(PHILOX_M1, c.z);
    let lo1 = PHILOX_M1 * c.z;
    return vec4<u32>(hi1 ^ c.y ^ k.x, lo1, hi0 ^ c.w ^ k.y, lo0);
}

// Philox4x32-10 block function (rng::philox4x32_10).
fn philox4x32_10(counter: vec4<u32>, key: vec2<u32>) -> vec4<u32> {
    var c = counter;
    var k = key;
    for (var round = 0u; round < PHILOX_ROUNDS; round++) {
        if round > 0u {
            k = vec2<u32>(k.x + PHILOX_W0, k.y + PHILOX_W1);
        }
        c = philox_round(c, k);
    }
    return c;
}

// Key of one filter in one run (rng::philox_key): [seed_lo, seed_hi ^ filter].
fn philox_key(seed_lo: u32, seed_hi: u32, filter_id: u32) -> vec2<u32> {
    return vec2<u32>(seed_lo, seed_hi ^ filter_id);
}

// Key of segment `seg` of a dispatch (layout::SegmentKeys::key): filter
// filter_base + seg of the run seed when seed_stride = 0, else filter
// filter_base of the run seed + seg * seed_stride (a 64-bit sum).
fn segment_key(p: KernelParams, seg: u32) -> vec2<u32> {
    if p.seed_stride == 0u {
        return philox_key(p.rng.seed_lo, p.rng.seed_hi, p.rng.filter_base + seg);
    }
    let add = seg * p.seed_stride;
    let lo = p.rng.seed_lo + add;
    let hi = p.rng.seed_hi + select(0u, 1u, lo < add);
    return philox_key(lo, hi, p.rng.filter_base);
}

// Counter of one draw (rng::philox_counter): [particle, step, stream, 0].
fn philox_counter(particle: u32, step: u32, stream: u32) -> vec4<u32> {
    return vec4<u32>(particle, step, stream, 0u);
}

// Uniform in (0, 1) from the top 23 bits (rng::u32_to_unit_f32); exact.
fn u32_to_unit_f32(x: u32) -> f32 {
    return (f32(x >> 9u) + 0.5) * 0x1p-23f;
}

// Uniform index in 0..n (resampling::uniform_index): mulhi(bits, n).
fn uniform_index(bits: u32, n: u32) -> u32 {
    return mulhi(bits, n);
}

// ln 2 split (rng::LN2_HI / LN2_LO, fdlibm's logf constants).
const LN2_HI: f32 = 0.6931381f;
const LN2_LO: f32 = 9.058001e-6f;
const SQRT2_F32: f32 = 1.4142135f;
const FRAC_PI_2_F32: f32 = 1.5707964f;

// Natural log of a positive normal f32 (rng::ln_positive): exponent split,
// m in [1/sqrt 2, sqrt 2), atanh series to s^9.
fn ln_positive(x: f32) -> f32 {
    let bits = bitcast<u32>(x);
    let e0 = i32((bits >> 23u) & 0xffu) - 127;
    let m0 = bitcast<f32>((bits & 0x007fffffu) | 0x3f800000u);
    let big = m0 > SQRT2_F32;
    let m = select(m0, 0.5 * m0, big);
    let e = select(e0, e0 + 1, big);
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let poly = 1.0 + s2 * (0.33333334f + s2 * (0.2f + s2 * (0.14285715f + s2 * 0.11111111f)));
    let ef = f32(e);
    return ef * LN2_HI + (ef * LN2_LO + 2.0 * s * poly);
}

// (cos(2 pi u), sin(2 pi u)) for u in [0, 1] (rng::cos_sin_turn): exact
// quarter-turn reduction, Taylor polynomials on [-pi/4, pi/4].
fn cos_sin_turn(u: f32) -> vec2<f32> {
    let t = 4.0 * u;
    let k = u32(t + 0.5);
    let f = t - f32(k);
    let r = f * FRAC_PI_2_F32;
    let r2 = r * r;
    let sin_r = r * (1.0 + r2 * (-0.16666667f + r2 * (0.008333334f + r2 * (-0.0001984127f + r2 * 2.7557319e-6f))));
    let cos_r = 1.0 + r2 * (-0.5 + r2 * (0.041666668f + r2 * (-0.0013888889f + r2 * (2.4801588e-5f + r2 * -2.755732e-7f))));
    let q = k & 3u;
    let odd = (q & 1u) == 1u;
    let c = select(cos_r, sin_r, odd);
    let s = select(sin_r, cos_r, odd);
    return vec2<f32>(select(c, -c, q == 1u || q == 2u), select(s, -s, q >= 2u));
}

// Two standard normals (rng::box_muller): r = sqrt(-2 ln u1), angle 2 pi u2.
fn box_muller(u1: f32, u2: f32) -> vec2<f32> {
    let r = sqrt(-2.0 * ln_positive(u1));
    let cs = cos_sin_turn(u2);
    return vec2<f32>(r * cs.x, r * cs.y);
}

// Four uniforms of one call, word order (rng::uniforms4).
fn uniforms4(key: vec2<u32>, particle: u32, step: u32, stream: u32) -> vec4<f32> {
    let x = philox4x32_10(philox_counter(particle, step, stream), key);
    return vec4<f32>(u32_to_unit_f32(x.x), u32_to_unit_f32(x.y), u32_to_unit_f32(x.z), u32_to_unit_f32(x.w));
}

// Four standard normals of one call (rng::normals4).
fn normals4(key: vec2<u32>, particle: u32, step: u32, stream: u32) -> vec4<f32> {
    let u = uniforms4(key, particle, step, stream);
    let a = box_muller(u.x, u.y);
    let b = box_muller(u.z, u.w);
    return vec4<f32>(a.x, a.y, b.x, b.y);
}
