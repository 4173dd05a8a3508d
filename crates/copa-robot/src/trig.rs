//! A fast `sin_cos` for joint angles: one range reduction, two short polynomials, and a branch-free
//! choice of quadrant, in a scalar form and an eight-lane form that the compiler turns into vector
//! instructions.

use std::f64::consts::FRAC_2_PI;

// pi / 2 split in three parts: the first two have trailing zero bits, so `k * part` is exact for
// the |k| < 2^16 this function accepts; the third carries the rest.
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_HI: f64 = 1.570_796_326_734_125_614_17;
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_MID: f64 = 6.077_100_506_303_965_976_6e-11;
#[allow(clippy::excessive_precision)] // the exact decimal forms of the split
const PIO2_LO: f64 = 2.022_266_248_795_950_631_54e-21;

/// Adding and subtracting this rounds a float of magnitude below 2^51 to a whole number; after the
/// addition the low bits of the sum's mantissa hold that whole number (two's complement).
const ROUNDER: f64 = 6_755_399_441_055_744.0;

/// Beyond this magnitude the standard library's reduction is used.
const FAST_RANGE: f64 = 6.0e4;

/// Sine series in `r^2` (`(-1)^n / (2n + 1)!`, n = 0..8): on `|r| <= pi / 4` the first omitted
/// term is below `5e-17`.
const SIN: [f64; 8] = [
    1.0,
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
];

/// Cosine series in `r^2` (`(-1)^n / (2n)!`, n = 0..9): the first omitted term is below `3e-18`.
const COS: [f64; 9] = [
    1.0,
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
];

/// Sine and cosine of a reduced argument `|r| <= pi / 4`.
#[inline(always)]
fn kernel(r: f64) -> (f64, f64) {
    let r2 = r * r;
    let mut s = SIN[7];
    for c in SIN[..7].iter().rev() {
        s = s * r2 + c;
    }
    let mut c = COS[8];
    for cc in COS[..8].iter().rev() {
        c = c * r2 + cc;
    }
    (s * r, c)
}

/// Reduces `x` by the nearest multiple `k` of `pi / 2`: `(r, k mod 4)`.
#[inline(always)]
fn reduce(x: f64) -> (f64, u64) {
    let shifted = x * FRAC_2_PI + ROUNDER;
    let quadrant = shifted.to_bits() & 3;
    let k = shifted - ROUNDER;
    (((x - k * PIO2_HI) - k * PIO2_MID) - k * PIO2_LO, quadrant)
}

/// Maps `(sin r, cos r)` to `(sin x, cos x)` for `x = r + quadrant * pi / 2`, without branches.
#[inline(always)]
fn unfold(s: f64, c: f64, quadrant: u64) -> (f64, f64) {
    let swap = 0u64.wrapping_sub(quadrant & 1);
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let sin_bits = (sb & !swap) | (cb & swap);
    let cos_bits = (cb & !swap) | (sb & swap);
    let sin_sign = (quadrant & 2) << 62;
    let cos_sign = ((quadrant + 1) & 2) << 62;
    (
        f64::from_bits(sin_bits ^ sin_sign),
        f64::from_bits(cos_bits ^ cos_sign),
    )
}

/// `(sin x, cos x)`, to within a few units in the last place for `|x| < 6e4`; larger or non-finite
/// arguments use the standard library.
#[inline]
#[must_use]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= FAST_RANGE {
        return x.sin_cos();
    }
    let (r, q) = reduce(x);
    let (s, c) = kernel(r);
    unfold(s, c, q)
}

/// Lanes of [`sin_cos_lanes`].
pub const LANES: usize = 8;

/// [`sin_cos`] of eight values at once (the same results, lane by lane), written as straight loops
/// over the lanes so that they run as vector instructions.
#[inline(always)]
pub fn sin_cos_lanes(x: &[f64; LANES], sin: &mut [f64; LANES], cos: &mut [f64; LANES]) {
    if !x.iter().all(|v| v.abs() < FAST_RANGE) {
        for ((v, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
            (*s, *c) = sin_cos(*v);
        }
        return;
    }
    let mut r = [0.0; LANES];
    let mut quadrant = [0u64; LANES];
    for l in 0..LANES {
        (r[l], quadrant[l]) = reduce(x[l]);
    }
    let mut r2 = [0.0; LANES];
    for l in 0..LANES {
        r2[l] = r[l] * r[l];
    }
    let mut s = [SIN[7]; LANES];
    for k in (0..7).rev() {
        for l in 0..LANES {
            s[l] = s[l] * r2[l] + SIN[k];
        }
    }
    let mut c = [COS[8]; LANES];
    for k in (0..8).rev() {
        for l in 0..LANES {
            c[l] = c[l] * r2[l] + COS[k];
        }
    }
    for l in 0..LANES {
        (sin[l], cos[l]) = unfold(s[l] * r[l], c[l], quadrant[l]);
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
        // Exact quadrant edges keep their signs.
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(-std::f64::consts::PI);
        assert!((s - 0.0).abs() < 1e-15 && (c + 1.0).abs() < 1e-15);
    }

    #[test]
    fn lanes_equal_the_scalar_form() {
        let mut x = [0.0; LANES];
        for round in 0..2000 {
            for (l, v) in x.iter_mut().enumerate() {
                *v = (f64::from(round) * 0.37 + l as f64 * 1.91).sin() * 9.0;
            }
            if round == 5 {
                x[3] = 1e7; // one lane outside the fast range
            }
            let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
            sin_cos_lanes(&x, &mut s, &mut c);
            for l in 0..LANES {
                assert_eq!((s[l], c[l]), sin_cos(x[l]), "lane {l} of {x:?}");
            }
        }
    }
}
