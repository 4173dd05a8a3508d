//! A fast `sin_cos` for joint angles: one range reduction, two short polynomials.

use std::f64::consts::FRAC_2_PI;

// pi / 2 split in three parts: the first two have trailing zero bits, so `k * part` is exact for
// the |k| < 2^16 this function accepts; the third carries the rest.
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_MID: f64 = 6.077_100_506_303_965_976_6e-11;
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_LO: f64 = 2.022_266_248_795_950_631_54e-21;

/// Adding and subtracting this rounds a float of magnitude below 2^51 to a whole number.
const ROUNDER: f64 = 6_755_399_441_055_744.0;

/// Beyond this magnitude the standard library's reduction is used.
const FAST_RANGE: f64 = 6.0e4;

/// `1 / n!` for odd `n = 1, 3, ..., 17` with alternating signs (sine series in `r^2`).
const SIN: [f64; 9] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];

/// `1 / n!` for even `n = 0, 2, ..., 18` with alternating signs (cosine series in `r^2`).
const COS: [f64; 10] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
    -1.0 / 6_402_373_705_728_000.0,
];

/// `(sin x, cos x)`, to within a few units in the last place for `|x| < 6e4`; larger or non-finite
/// arguments use the standard library.
///
/// On `|r| <= pi / 4` after reduction the truncated Taylor series' remainders are below `1e-19`.
#[inline]
#[must_use]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= FAST_RANGE {
        return x.sin_cos();
    }
    // Round to nearest by the 1.5 * 2^52 trick (no libm call on baseline x86-64).
    let k = (x * FRAC_2_PI + ROUNDER) - ROUNDER;
    let r = ((x - k * PIO2_HI) - k * PIO2_MID) - k * PIO2_LO;
    let r2 = r * r;
    let mut s = SIN[8];
    for c in SIN[..8].iter().rev() {
        s = s * r2 + c;
    }
    let s = s * r;
    let mut c = COS[9];
    for cc in COS[..9].iter().rev() {
        c = c * r2 + cc;
    }
    // `k` is a whole number below 2^16 in magnitude, so the cast is exact.
    match (k as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_standard_library() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = f64::from(i) * 1.0e-4 * std::f64::consts::PI;
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
        }
        assert!(worst < 4e-16, "worst {worst}");
        let (s, c) = sin_cos(1e9);
        assert_eq!((s, c), 1e9f64.sin_cos());
        assert!(sin_cos(f64::NAN).0.is_nan());
    }
}
