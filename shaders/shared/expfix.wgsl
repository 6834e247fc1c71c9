// exp(d) for d <= 0 in integer arithmetic only, so the CPU twin
// (backend::cpu::expfix::exp_nonpositive, kept in sync with this file) gives
// the same bits on every device: WGSL's exp is only accurate to a few ulp and
// differs between drivers, which moved ~2% of the ancestors at N = 10^6.
//
//   D = trunc(-d * 2^24)                     (exact scaling, then truncation)
//   P = D * round(log2(e) * 2^31)            (64-bit, from mulhi and the low word)
//   -d log2(e) = k + x: k = P >> 55, x = bits 24..54 of P (31-bit fraction)
//   2^-x = T[x >> 25] * (1 - a + a^2/2 - a^3/6), a = (x mod 2^25) 2^-31 ln 2
//   result = 2^-x 2^-k, rounded to 24 bits (round half up), 0 below 2^-126.
// Accuracy about 1.5 ulp against the exact exp of d; inputs below -104 give 0.
//#import rng

const EXPFIX_LOG2E_31: u32 = 3098164009u;  // round(log2(e) 2^31)
const EXPFIX_LN2_32: u32 = 2977044472u;    // round(ln(2) 2^32)
const EXPFIX_SIXTH_32: u32 = 715827883u;   // round(2^32 / 6)

// T[j] = round(2^(31 - j / 64)).
const EXPFIX_TABLE = array<u32, 64>(
    2147483648u, 2124350982u, 2101467502u, 2078830522u, 2056437387u, 2034285470u, 2012372174u, 1990694927u,
    1969251188u, 1948038440u, 1927054196u, 1906295993u, 1885761398u, 1865448001u, 1845353420u, 1825475297u,
    1805811301u, 1786359126u, 1767116489u, 1748081133u, 1729250827u, 1710623359u, 1692196547u, 1673968228u,
    1655936265u, 1638098541u, 1620452965u, 1602997467u, 1585730000u, 1568648537u, 1551751076u, 1535035634u,
    1518500250u, 1502142985u, 1485961921u, 1469955159u, 1454120821u, 1438457051u, 1422962010u, 1407633882u,
    1392470869u, 1377471191u, 1362633090u, 1347954824u, 1333434672u, 1319070932u, 1304861917u, 1290805962u,
    1276901417u, 1263146652u, 1249540052u, 1236080024u, 1222764986u, 1209593378u, 1196563654u, 1183674286u,
    1170923762u, 1158310587u, 1145833280u, 1133490379u, 1121280436u, 1109202018u, 1097253708u, 1085434106u
);

fn exp_nonpositive(d: f32) -> f32 {
    if !(d > -104.0) {
        return 0.0;
    }
    let big = u32(max(-d, 0.0) * 16777216.0);
    let hi = mulhi(big, EXPFIX_LOG2E_31);
    let lo = big * EXPFIX_LOG2E_31;
    let k = hi >> 23u;
    if k >= 126u {
        return 0.0;
    }
    let frac = ((hi & 0x7FFFFFu) << 8u) | (lo >> 24u);
    let xl = frac & 0x1FFFFFFu;
    let a38 = mulhi(xl << 7u, EXPFIX_LN2_32);
    let sq = mulhi(a38, a38);
    let cube = mulhi(sq, a38);
    let p = 0x80000000u - (a38 >> 7u) + (sq >> 14u) - mulhi(cube >> 19u, EXPFIX_SIXTH_32);
    let t31 = mulhi(EXPFIX_TABLE[frac >> 25u], p) << 1u;
    let r = (t31 + 64u) >> 7u;
    if r >= 0x1000000u {
        return bitcast<f32>((127u - k) << 23u);
    }
    return bitcast<f32>(((126u - k) << 23u) | (r & 0x7FFFFFu));
}
