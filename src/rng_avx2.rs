//! [`super::philox4x32_10_lanes`] for eight lanes with AVX2 intrinsics:
//! the same rounds, the 32 x 32 -> 64 bit products of even and odd lanes
//! by `vpmuludq` and their halves put back in place by dword shuffles and
//! blends
//! (the compiler's own vectorisation of the generic code shuffles across
//! the 128-bit halves instead, about twice the work). Integer arithmetic:
//! the words are the generic code's exactly (tested).

use std::arch::x86_64::{
    __m256i, _mm256_blend_epi32, _mm256_loadu_si256, _mm256_mul_epu32, _mm256_set1_epi32,
    _mm256_shuffle_epi32, _mm256_storeu_si256, _mm256_xor_si256,
};

use super::{PHILOX_M0, PHILOX_M1, PHILOX_ROUNDS, PHILOX_W0, PHILOX_W1};

/// High and low words of `a * m` per lane (`m` the same in every lane).
#[inline]
#[target_feature(enable = "avx2")]
fn mul_hi_lo(a: __m256i, m: __m256i) -> (__m256i, __m256i) {
    // vpmuludq reads the low dword of each qword: the even lanes of `a`, and
    // of `a` with its dword pairs swapped, the odd lanes
    let even = _mm256_mul_epu32(a, m);
    let odd = _mm256_mul_epu32(_mm256_shuffle_epi32::<0b10_11_00_01>(a), m);
    // dword shuffles rather than qword shifts (measured a little faster on
    // an AMD Zen 2: 7.6 -> 7.2 ns per particle for two blocks)
    let hi = _mm256_blend_epi32::<0b1010_1010>(_mm256_shuffle_epi32::<0b11_11_01_01>(even), odd);
    let lo = _mm256_blend_epi32::<0b1010_1010>(even, _mm256_shuffle_epi32::<0b10_10_00_00>(odd));
    (hi, lo)
}

/// Philox4x32-10 of eight counters (word-major, as the generic lanes).
#[inline]
#[target_feature(enable = "avx2")]
pub fn philox8(ctr: &[[u32; 8]; 4], key: [u32; 2]) -> [[u32; 8]; 4] {
    // SAFETY: the loads and stores are of [u32; 8] arrays, 32 bytes each
    // (unaligned access is what loadu/storeu do).
    let ld = |a: &[u32; 8]| unsafe { _mm256_loadu_si256(a.as_ptr().cast::<__m256i>()) };
    let (mut c0, mut c1, mut c2, mut c3) = (ld(&ctr[0]), ld(&ctr[1]), ld(&ctr[2]), ld(&ctr[3]));
    let m0 = _mm256_set1_epi32(PHILOX_M0 as i32);
    let m1 = _mm256_set1_epi32(PHILOX_M1 as i32);
    let mut k = key;
    for round in 0..PHILOX_ROUNDS {
        if round > 0 {
            k = [k[0].wrapping_add(PHILOX_W0), k[1].wrapping_add(PHILOX_W1)];
        }
        let (hi0, lo0) = mul_hi_lo(c0, m0);
        let (hi1, lo1) = mul_hi_lo(c2, m1);
        let k0 = _mm256_set1_epi32(k[0] as i32);
        let k1 = _mm256_set1_epi32(k[1] as i32);
        let n0 = _mm256_xor_si256(_mm256_xor_si256(hi1, c1), k0);
        let n2 = _mm256_xor_si256(_mm256_xor_si256(hi0, c3), k1);
        (c0, c1, c2, c3) = (n0, lo1, n2, lo0);
    }
    let mut out = [[0u32; 8]; 4];
    for (o, c) in out.iter_mut().zip([c0, c1, c2, c3]) {
        // SAFETY: as the loads.
        unsafe { _mm256_storeu_si256(o.as_mut_ptr().cast::<__m256i>(), c) };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::philox8;

    #[test]
    fn the_avx2_rounds_give_the_generic_words() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let mut x = 0x1234_5678u32;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x
        };
        for _ in 0..1000 {
            let ctr: [[u32; 8]; 4] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            let key = [next(), next()];
            // SAFETY: the CPU has AVX2 (checked above).
            let fast = unsafe { philox8(&ctr, key) };
            for l in 0..8 {
                let one =
                    super::super::philox4x32_10([ctr[0][l], ctr[1][l], ctr[2][l], ctr[3][l]], key);
                assert_eq!(
                    [fast[0][l], fast[1][l], fast[2][l], fast[3][l]],
                    one,
                    "lane {l}"
                );
            }
        }
    }
}
