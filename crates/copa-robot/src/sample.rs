//! Seeded sampling, shared by the IK restarts and the collision fit's excess measure: one
//! generator type, configurations within joint limits, and points on triangles.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The generator behind every seeded draw of this crate.
pub(crate) type Generator = Pcg64Mcg;

/// A generator started from `seed`.
pub(crate) fn generator(seed: u64) -> Generator {
    Generator::seed_from_u64(seed)
}

/// Writes a configuration drawn uniformly within `[lower, upper]` into `out`; a joint without
/// finite limits is drawn within half a turn of its value in `around`.
pub(crate) fn configuration<R: Rng + ?Sized>(
    rng: &mut R,
    lower: &[f64],
    upper: &[f64],
    around: &[f64],
    out: &mut [f64],
) {
    for (k, x) in out.iter_mut().enumerate() {
        let (lo, hi) = (lower[k], upper[k]);
        *x = if lo.is_finite() && hi.is_finite() {
            if hi > lo {
                rng.random_range(lo..=hi)
            } else {
                lo
            }
        } else {
            around[k] + rng.random_range(-std::f64::consts::PI..=std::f64::consts::PI)
        };
    }
}

/// A point drawn uniformly over the triangle `abc`.
pub(crate) fn triangle_point<R: Rng + ?Sized>(
    rng: &mut R,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> Point3<f64> {
    let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    a + (b - a) * u + (c - a) * v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_within_limits_and_triangles() {
        let mut rng = generator(4);
        let (lo, hi) = ([-1.0, 0.5, f64::NEG_INFINITY], [1.0, 0.5, f64::INFINITY]);
        let mut q = [0.0; 3];
        for _ in 0..1000 {
            configuration(&mut rng, &lo, &hi, &[0.0, 0.0, 10.0], &mut q);
            assert!((-1.0..=1.0).contains(&q[0]));
            assert_eq!(q[1], 0.5);
            assert!((q[2] - 10.0).abs() <= std::f64::consts::PI);
        }
        let (a, b, c) = (
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        );
        let mut mean = nalgebra::Vector3::zeros();
        for _ in 0..4000 {
            let p = triangle_point(&mut rng, &a, &b, &c);
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x + p.y <= 1.0 + 1e-12 && p.z == 0.0);
            mean += p.coords / 4000.0;
        }
        // The centroid of the triangle is (1/3, 1/3).
        assert!((mean.x - 1.0 / 3.0).abs() < 0.02 && (mean.y - 1.0 / 3.0).abs() < 0.02);
    }
}
