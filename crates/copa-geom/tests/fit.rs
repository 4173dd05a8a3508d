//! Tests of `copa_geom::fit` (planes, lines, RANSAC) and `copa_geom::hull` on seeded synthetic data.

use copa_geom::GeomError;
use copa_geom::fit::{
    Line2, Line3, Plane, RansacSettings, fit_line_2d, fit_line_3d, fit_plane_lsq, ransac_line_2d,
    ransac_line_3d, ransac_plane,
};
use copa_geom::hull::{RotatedRect, convex_hull, min_area_rect};
use nalgebra::{Point2, Point3, Unit, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// A standard normal sample (Box-Muller).
fn gauss(rng: &mut Pcg64) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // in (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

/// Two unit vectors completing `n` to an orthonormal basis.
fn basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = n.cross(&helper).normalize();
    let e2 = n.cross(&e1);
    (e1, e2)
}

/// The ground truth of a synthetic plane scene.
struct PlaneScene {
    points: Vec<Point3<f64>>,
    is_inlier: Vec<bool>,
    normal: Unit<Vector3<f64>>,
    d: f64,
}

/// `n` points, a fraction `outlier_ratio` uniform in a box around the plane, the rest on a 0.8 m
/// square patch of the plane with Gaussian noise of `sigma` along the normal.
fn plane_scene(n: usize, outlier_ratio: f64, sigma: f64, seed: u64) -> PlaneScene {
    let mut rng = Pcg64::seed_from_u64(seed);
    let normal = Unit::new_normalize(Vector3::new(0.1, -0.2, 1.0));
    let p0 = Point3::new(0.1, 0.2, 0.8);
    let d = -normal.dot(&p0.coords);
    let (e1, e2) = basis(&normal);
    let n_out = (n as f64 * outlier_ratio).round() as usize;
    let mut points = Vec::with_capacity(n);
    let mut is_inlier = Vec::with_capacity(n);
    for i in 0..n {
        // Interleave outliers and inliers so neither sits in one block of indices.
        let outlier = (i * n_out) / n != ((i + 1) * n_out) / n;
        if outlier {
            points.push(Point3::new(
                rng.random_range(-0.4..0.6),
                rng.random_range(-0.3..0.7),
                rng.random_range(0.5..1.1),
            ));
        } else {
            let a = rng.random_range(-0.4..0.4);
            let b = rng.random_range(-0.4..0.4);
            let off = sigma * gauss(&mut rng);
            points.push(p0 + e1 * a + e2 * b + normal.into_inner() * off);
        }
        is_inlier.push(!outlier);
    }
    PlaneScene {
        points,
        is_inlier,
        normal,
        d,
    }
}

/// Normal angle (degrees) and offset error (metres) of `plane` against the truth, ignoring the sign.
fn plane_errors(plane: &Plane, normal: &Unit<Vector3<f64>>, d: f64) -> (f64, f64) {
    let aligned = if plane.normal.dot(normal) < 0.0 {
        plane.flipped()
    } else {
        *plane
    };
    let angle = aligned
        .normal
        .dot(normal)
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees();
    (angle, (aligned.d - d).abs())
}

/// Asserts the RANSAC tolerances: normal within 1 degree, offset within 2 mm, at least 95 % of the
/// true inliers found, at most 5 % of the outliers accepted (about 1.7 % of them lie inside the
/// +-5 mm band by chance), and an inlier RMS consistent with sigma = 2 mm.
fn check_plane_fit(scene: &PlaneScene, settings: &RansacSettings) {
    let fit = ransac_plane(&scene.points, settings).expect("fit");
    let (angle, offset) = plane_errors(&fit.plane, &scene.normal, scene.d);
    assert!(angle < 1.0, "normal off by {angle} deg");
    assert!(offset < 0.002, "offset off by {offset} m");
    let true_in = scene.is_inlier.iter().filter(|&&b| b).count();
    let true_out = scene.points.len() - true_in;
    let found_in = fit.inliers.iter().filter(|&&i| scene.is_inlier[i]).count();
    let found_out = fit.inliers.len() - found_in;
    assert!(
        found_in as f64 >= 0.95 * true_in as f64,
        "recall {found_in}/{true_in}"
    );
    assert!(
        found_out as f64 <= 0.05 * true_out as f64,
        "accepted {found_out}/{true_out} outliers"
    );
    assert!(fit.rms > 0.001 && fit.rms < 0.003, "rms {}", fit.rms);
    assert!(fit.inliers.windows(2).all(|w| w[0] < w[1]), "ascending");
    for &i in &fit.inliers {
        assert!(fit.plane.signed_distance(&scene.points[i]).abs() <= settings.threshold);
    }
    // Sign convention: the largest component (z here) is positive.
    assert!(fit.plane.normal.z > 0.0);
    assert!(fit.iterations >= 1 && fit.iterations <= settings.iterations);
}

#[test]
fn ransac_plane_noise_2mm_and_30_percent_outliers() {
    for seed in [1, 2, 3] {
        let scene = plane_scene(3000, 0.3, 0.002, 100 + seed);
        check_plane_fit(
            &scene,
            &RansacSettings {
                seed,
                ..RansacSettings::default()
            },
        );
    }
}

#[test]
fn ransac_plane_large_cloud_uses_subsample_and_still_fits() {
    // More than the 20k scoring points, so hypotheses are scored on a subsample; the inliers must
    // still be collected over the whole cloud.
    let scene = plane_scene(50_000, 0.3, 0.002, 7);
    check_plane_fit(&scene, &RansacSettings::default());
    let fit = ransac_plane(&scene.points, &RansacSettings::default()).expect("fit");
    assert!(fit.inliers.iter().any(|&i| i > 40_000));
    assert!(fit.inliers.len() > 30_000);
}

#[test]
fn ransac_plane_is_deterministic() {
    let scene = plane_scene(5000, 0.3, 0.002, 11);
    let s = RansacSettings {
        seed: 42,
        ..RansacSettings::default()
    };
    let a = ransac_plane(&scene.points, &s).expect("fit");
    let b = ransac_plane(&scene.points, &s).expect("fit");
    assert_eq!(a, b);
    assert_eq!(a.inliers, b.inliers);
    assert_eq!(a.plane, b.plane);
}

#[test]
fn ransac_plane_ignores_non_finite_points() {
    let scene = plane_scene(2000, 0.3, 0.002, 5);
    let bad = [
        Point3::new(f64::NAN, 0.0, 0.0),
        Point3::new(0.0, f64::INFINITY, 0.8),
        Point3::new(0.1, 0.2, f64::NEG_INFINITY),
        Point3::new(f64::NAN, f64::NAN, f64::NAN),
    ];
    let mut dirty = Vec::new();
    let mut clean_index = Vec::new(); // dirty index -> clean index
    for (i, p) in scene.points.iter().enumerate() {
        if i % 97 == 0 {
            dirty.push(bad[(i / 97) % bad.len()]);
            clean_index.push(None);
        }
        dirty.push(*p);
        clean_index.push(Some(i));
    }
    dirty.push(bad[0]);
    clean_index.push(None);
    let s = RansacSettings::default();
    let clean_fit = ransac_plane(&scene.points, &s).expect("clean fit");
    let dirty_fit = ransac_plane(&dirty, &s).expect("dirty fit");
    // The finite points are drawn in the same order, so the result is identical up to the indices.
    assert_eq!(clean_fit.plane, dirty_fit.plane);
    assert_eq!(clean_fit.rms, dirty_fit.rms);
    let mapped: Vec<usize> = dirty_fit
        .inliers
        .iter()
        .map(|&i| clean_index[i].expect("a non-finite point was reported as an inlier"))
        .collect();
    assert_eq!(mapped, clean_fit.inliers);
    let plane = fit_plane_lsq(&dirty).expect("lsq ignores non-finite points");
    assert!(plane.d.is_finite());
}

#[test]
fn ransac_plane_errors() {
    let s = RansacSettings::default();
    let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
    assert!(matches!(
        ransac_plane(&[], &s),
        Err(GeomError::TooFewPoints {
            needed: 3,
            got: 0,
            ..
        })
    ));
    assert!(matches!(
        ransac_plane(&[p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0)], &s),
        Err(GeomError::TooFewPoints { got: 2, .. })
    ));
    assert!(matches!(
        ransac_plane(
            &[p(0.0, 0.0, 0.0), p(1.0, 0.0, 0.0), p(f64::NAN, 1.0, 0.0)],
            &s
        ),
        Err(GeomError::TooFewPoints { got: 2, .. })
    ));
    let collinear: Vec<Point3<f64>> = (0..50).map(|i| p(i as f64 * 0.01, 0.5, 0.2)).collect();
    assert!(matches!(
        ransac_plane(&collinear, &s),
        Err(GeomError::Degenerate { .. })
    ));
    // A huge iteration budget on degenerate input still returns (consecutive-degenerate cap).
    let huge = RansacSettings {
        iterations: usize::MAX,
        ..s
    };
    assert!(matches!(
        ransac_plane(&collinear, &huge),
        Err(GeomError::Degenerate { .. })
    ));
    let same = vec![p(0.3, 0.3, 0.3); 10];
    assert!(matches!(
        ransac_plane(&same, &s),
        Err(GeomError::Degenerate { .. })
    ));

    let good: Vec<Point3<f64>> = (0..30)
        .map(|i| p((i % 6) as f64, (i / 6) as f64, 1.0))
        .collect();
    for bad in [
        RansacSettings {
            threshold: 0.0,
            ..s
        },
        RansacSettings {
            threshold: -0.01,
            ..s
        },
        RansacSettings {
            threshold: f64::NAN,
            ..s
        },
        RansacSettings {
            threshold: f64::INFINITY,
            ..s
        },
        RansacSettings { iterations: 0, ..s },
    ] {
        assert!(matches!(
            bad.validate(),
            Err(GeomError::InvalidParameter { .. })
        ));
        assert!(matches!(
            ransac_plane(&good, &bad),
            Err(GeomError::InvalidParameter { .. })
        ));
    }
    assert_eq!(s.validate(), Ok(()));
    assert_eq!(RansacSettings::table().validate(), Ok(()));
}

#[test]
fn ransac_settings_defaults() {
    let d = RansacSettings::default();
    assert_eq!(
        d,
        RansacSettings {
            threshold: 0.005,
            iterations: 1000,
            seed: 0,
            refit: true
        }
    );
    let t = RansacSettings::table();
    assert_eq!(t.threshold, 0.0075);
    assert_eq!(t.iterations, 1000);
    assert!(t.refit);
}

#[test]
fn ransac_plane_refit_is_lsq_on_hypothesis_inliers() {
    let scene = plane_scene(3000, 0.3, 0.002, 21);
    let s = RansacSettings::default();
    // Without refit: the winning 3-point hypothesis, which passes through its sample points.
    let raw = ransac_plane(&scene.points, &RansacSettings { refit: false, ..s }).expect("fit");
    let on_plane = scene
        .points
        .iter()
        .filter(|p| raw.plane.signed_distance(p).abs() < 1e-12)
        .count();
    assert!(on_plane >= 3, "{on_plane} points on the sample plane");
    // With refit (same seed, so the same hypothesis): the least-squares plane of the hypothesis'
    // inliers, and the inliers of that plane.
    let refit = ransac_plane(&scene.points, &s).expect("fit");
    assert_eq!(refit.iterations, raw.iterations);
    let raw_inliers: Vec<Point3<f64>> = raw.inliers.iter().map(|&i| scene.points[i]).collect();
    let lsq = fit_plane_lsq(&raw_inliers).expect("lsq");
    assert!(refit.plane.normal.dot(&lsq.normal) > 1.0 - 1e-12);
    assert!((refit.plane.d - lsq.d).abs() < 1e-12);
    let expect: Vec<usize> = (0..scene.points.len())
        .filter(|&i| refit.plane.signed_distance(&scene.points[i]).abs() <= s.threshold)
        .collect();
    assert_eq!(refit.inliers, expect);
    let ss: f64 = expect
        .iter()
        .map(|&i| refit.plane.signed_distance(&scene.points[i]).powi(2))
        .sum();
    assert!((refit.rms - (ss / expect.len() as f64).sqrt()).abs() < 1e-15);
    // The refit is at least as close to the truth as the raw hypothesis here.
    let (raw_angle, _) = plane_errors(&raw.plane, &scene.normal, scene.d);
    let (fit_angle, _) = plane_errors(&refit.plane, &scene.normal, scene.d);
    assert!(fit_angle <= raw_angle, "{fit_angle} vs {raw_angle}");
}

#[test]
fn ransac_plane_stops_early_on_clean_data() {
    let scene = plane_scene(2000, 0.0, 0.0005, 3);
    let fit = ransac_plane(&scene.points, &RansacSettings::default()).expect("fit");
    assert_eq!(fit.inliers.len(), 2000);
    // With an inlier ratio of 1 the adaptive count is 0 after the first good hypothesis.
    assert!(fit.iterations <= 5, "{} iterations", fit.iterations);
}

#[test]
fn fit_plane_lsq_exact_and_errors() {
    let n = Unit::new_normalize(Vector3::new(-0.3, 0.9, 0.2));
    let p0 = Point3::new(1.0, -2.0, 0.5);
    let (e1, e2) = basis(&n);
    let pts: Vec<Point3<f64>> = (0..25)
        .map(|i| p0 + e1 * ((i % 5) as f64 - 2.0) + e2 * ((i / 5) as f64 * 0.3))
        .collect();
    let plane = fit_plane_lsq(&pts).expect("fit");
    let (angle, offset) = plane_errors(&plane, &n, -n.dot(&p0.coords));
    assert!(angle < 1e-6 && offset < 1e-12, "{angle} {offset}");
    assert!(plane.normal.y > 0.0, "largest component made positive");
    for p in &pts {
        assert!(plane.signed_distance(p).abs() < 1e-12);
    }
    assert!(matches!(
        fit_plane_lsq(&pts[..2]),
        Err(GeomError::TooFewPoints { got: 2, .. })
    ));
    let line: Vec<Point3<f64>> = (0..10).map(|i| p0 + e1 * i as f64).collect();
    assert!(matches!(
        fit_plane_lsq(&line),
        Err(GeomError::Degenerate { .. })
    ));
}

#[test]
fn plane_methods() {
    let n = Unit::new_normalize(Vector3::new(1.0, 2.0, 2.0)); // (1, 2, 2) / 3
    let q = Point3::new(0.0, 0.0, 3.0);
    let plane = Plane::from_point_normal(&q, &n);
    assert!((plane.d + 2.0).abs() < 1e-15);
    let p = Point3::new(1.0, 1.0, 1.0); // n.p = 5/3
    assert!((plane.signed_distance(&p) - (5.0 / 3.0 - 2.0)).abs() < 1e-15);
    let proj = plane.project(&p);
    assert!(plane.signed_distance(&proj).abs() < 1e-15);
    assert!(
        (proj - p).cross(&n).norm() < 1e-15,
        "projection is along the normal"
    );
    let f = plane.flipped();
    assert!((f.signed_distance(&p) + plane.signed_distance(&p)).abs() < 1e-15);
    let c = plane.point();
    assert!(plane.signed_distance(&c).abs() < 1e-15);
    assert!((c.coords.norm() - 2.0).abs() < 1e-15);
    assert!(c.coords.cross(&n).norm() < 1e-15);
    let towards = plane.oriented_towards(&Point3::origin());
    assert!(towards.signed_distance(&Point3::origin()) >= 0.0);
    assert!(plane.angle_to(&f) < 1e-12);
}

/// Points along `dir` through `p0`, parameters in [-1, 1], with isotropic Gaussian noise `sigma`.
fn noisy_line_2d(
    p0: Point2<f64>,
    dir: Vector2<f64>,
    sigma: f64,
    n: usize,
    seed: u64,
) -> Vec<Point2<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let t = rng.random_range(-1.0..1.0);
            let noise = Vector2::new(gauss(&mut rng), gauss(&mut rng)) * sigma;
            p0 + dir * t + noise
        })
        .collect()
}

fn angle_between_2d(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    (a.dot(b).abs() / (a.norm() * b.norm())).min(1.0).acos()
}

#[test]
fn tls_line_2d_within_half_a_degree() {
    for (i, angle) in [0.0, 30.0, -65.0, 120.0].into_iter().enumerate() {
        let dir = Vector2::new(deg(angle).cos(), deg(angle).sin());
        let pts = noisy_line_2d(Point2::new(0.4, -0.2), dir, 0.005, 500, i as u64);
        let line = fit_line_2d(&pts).expect("fit");
        let err = angle_between_2d(&line.direction, &dir).to_degrees();
        assert!(err < 0.5, "angle {angle}: direction off by {err} deg");
        assert!(line.distance(&Point2::new(0.4, -0.2)) < 0.002);
    }
}

#[test]
fn tls_line_2d_near_vertical_where_regression_fails() {
    // 89.95 degrees: x barely changes along the line while the noise in x is larger, so an ordinary
    // regression of y on x gives a slope that is far off (attenuation bias).
    let dir = Vector2::new(deg(89.95).cos(), deg(89.95).sin());
    let pts = noisy_line_2d(Point2::new(2.0, 1.0), dir, 0.005, 400, 9);
    let line = fit_line_2d(&pts).expect("fit");
    let err = angle_between_2d(&line.direction, &dir).to_degrees();
    assert!(err < 0.5, "direction off by {err} deg");
    assert!(line.direction.y > 0.0, "largest component positive");

    // Ordinary least squares y = a x + b on the same data, to show the case is hard for it.
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.x).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.y).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.x - mx) * (p.y - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.x - mx).powi(2)).sum();
    let ols = Vector2::new(1.0, sxy / sxx);
    let ols_err = angle_between_2d(&ols, &dir).to_degrees();
    assert!(ols_err > 2.0, "OLS off by only {ols_err} deg");

    // Exactly vertical, noise-free in x.
    let vertical: Vec<Point2<f64>> = (0..20).map(|i| Point2::new(0.3, i as f64 * 0.1)).collect();
    let v = fit_line_2d(&vertical).expect("fit");
    assert!((v.direction.into_inner() - Vector2::y()).norm() < 1e-12);
    assert!((v.point.x - 0.3).abs() < 1e-12);
}

#[test]
fn line_2d_methods_and_errors() {
    let line = Line2 {
        point: Point2::new(1.0, 1.0),
        direction: Unit::new_normalize(Vector2::new(1.0, 1.0)),
    };
    let p = Point2::new(1.0, 3.0);
    assert!((line.distance(&p) - 2f64.sqrt()).abs() < 1e-12);
    assert!((line.project_param(&p) - 2f64.sqrt()).abs() < 1e-12);
    assert!((line.project_param(&Point2::new(0.0, 0.0)) + 2f64.sqrt()).abs() < 1e-12);
    assert!((line.project(&p) - Point2::new(2.0, 2.0)).norm() < 1e-12);
    assert!(matches!(
        fit_line_2d(&[Point2::new(0.0, 0.0)]),
        Err(GeomError::TooFewPoints { got: 1, .. })
    ));
    assert!(matches!(
        fit_line_2d(&[Point2::new(0.0, 0.0), Point2::new(f64::NAN, 1.0)]),
        Err(GeomError::TooFewPoints { got: 1, .. })
    ));
    assert!(matches!(
        fit_line_2d(&[Point2::new(0.5, 0.5); 4]),
        Err(GeomError::Degenerate { .. })
    ));
}

#[test]
fn tls_line_3d_within_half_a_degree() {
    let mut rng = Pcg64::seed_from_u64(77);
    for dir in [
        Vector3::new(1.0, 2.0, -0.5),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(-0.3, 0.01, 0.02),
    ] {
        let dir = dir.normalize();
        let p0 = Point3::new(0.2, -0.1, 0.9);
        let pts: Vec<Point3<f64>> = (0..500)
            .map(|_| {
                let t = rng.random_range(-0.5..0.5);
                let noise = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * 0.003;
                p0 + dir * t + noise
            })
            .collect();
        let line = fit_line_3d(&pts).expect("fit");
        let err = line.direction.dot(&dir).abs().min(1.0).acos().to_degrees();
        assert!(err < 0.5, "direction off by {err} deg");
        assert!(line.distance(&p0) < 0.002);
    }
    let line = Line3 {
        point: Point3::origin(),
        direction: Vector3::z_axis(),
    };
    let p = Point3::new(3.0, 4.0, -2.0);
    assert!((line.distance(&p) - 5.0).abs() < 1e-12);
    assert!((line.project_param(&p) + 2.0).abs() < 1e-12);
    assert!((line.project(&p) - Point3::new(0.0, 0.0, -2.0)).norm() < 1e-12);
    assert!(matches!(
        fit_line_3d(&[Point3::new(0.0, 0.0, 0.0)]),
        Err(GeomError::TooFewPoints { got: 1, .. })
    ));
    assert!(matches!(
        fit_line_3d(&[Point3::new(1.0, 2.0, 3.0); 3]),
        Err(GeomError::Degenerate { .. })
    ));
}

#[test]
fn ransac_lines_reject_outliers() {
    let mut rng = Pcg64::seed_from_u64(5);
    let dir2 = Vector2::new(deg(100.0).cos(), deg(100.0).sin());
    let mut pts2 = noisy_line_2d(Point2::new(0.0, 0.0), dir2, 0.002, 700, 6);
    for _ in 0..300 {
        pts2.push(Point2::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ));
    }
    let s = RansacSettings::default();
    let fit2 = ransac_line_2d(&pts2, &s).expect("fit");
    assert!(angle_between_2d(&fit2.line.direction, &dir2).to_degrees() < 0.5);
    assert!(fit2.inliers.iter().filter(|&&i| i < 700).count() >= 650);
    assert!(fit2.inliers.iter().filter(|&&i| i >= 700).count() <= 15);
    assert_eq!(fit2, ransac_line_2d(&pts2, &s).expect("fit"));

    let dir3 = Vector3::new(0.2, -0.5, 0.8).normalize();
    let mut pts3: Vec<Point3<f64>> = (0..700)
        .map(|_| {
            let t = rng.random_range(-0.5..0.5);
            let noise = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * 0.001;
            Point3::new(0.1, 0.1, 0.5) + dir3 * t + noise
        })
        .collect();
    for _ in 0..300 {
        pts3.push(Point3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.0..1.0),
        ));
    }
    pts3.push(Point3::new(f64::NAN, 0.0, 0.0));
    let fit3 = ransac_line_3d(&pts3, &s).expect("fit");
    assert!(
        fit3.line
            .direction
            .dot(&dir3)
            .abs()
            .min(1.0)
            .acos()
            .to_degrees()
            < 0.5
    );
    assert!(fit3.inliers.iter().filter(|&&i| i < 700).count() >= 650);
    assert!(fit3.inliers.iter().filter(|&&i| i >= 700).count() <= 5);
    assert!(!fit3.inliers.contains(&1000));
    assert!(matches!(
        ransac_line_3d(&pts3[..1], &s),
        Err(GeomError::TooFewPoints { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// Convex hull and minimum-area rectangle.

fn cross(o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
}

/// Strict hull vertices by brute force: `a` is a vertex if some `b` makes `(a, b)` a hull edge,
/// that is every point is on its left or on the closed segment `[a, b]`.
fn brute_hull_vertices(pts: &[Point2<f64>]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for a in pts {
        let is_vertex = pts.iter().any(|b| {
            b != a
                && pts.iter().all(|q| {
                    let c = cross(a, b, q);
                    c > 0.0
                        || (c == 0.0
                            && (q - a).dot(&(b - a)) >= 0.0
                            && (q - b).dot(&(a - b)) >= 0.0)
                })
        });
        if is_vertex {
            out.push((a.x, a.y));
        }
    }
    if out.is_empty() {
        // Zero or one distinct point.
        out.extend(pts.iter().map(|p| (p.x, p.y)));
    }
    out.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    out.dedup();
    out
}

#[test]
fn convex_hull_matches_brute_force_on_random_sets() {
    let mut rng = Pcg64::seed_from_u64(3);
    for trial in 0..120 {
        let n = [0, 1, 2, 3, 4, 6, 10, 30, 80][trial % 9];
        // Small integer grids force duplicates and collinear points; exact in f64.
        let grid = [3, 6, 20][trial % 3];
        let pts: Vec<Point2<f64>> = (0..n)
            .map(|_| {
                Point2::new(
                    rng.random_range(0..grid) as f64,
                    rng.random_range(0..grid) as f64,
                )
            })
            .collect();
        let hull = convex_hull(&pts);
        let mut got: Vec<(f64, f64)> = hull.iter().map(|p| (p.x, p.y)).collect();
        got.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        let before = got.len();
        got.dedup();
        assert_eq!(before, got.len(), "duplicates in hull {hull:?}");
        assert_eq!(got, brute_hull_vertices(&pts), "points {pts:?}");
        if hull.len() >= 3 {
            for i in 0..hull.len() {
                let (a, b, c) = (
                    hull[i],
                    hull[(i + 1) % hull.len()],
                    hull[(i + 2) % hull.len()],
                );
                assert!(cross(&a, &b, &c) > 0.0, "not strictly counter-clockwise");
                for q in &pts {
                    assert!(cross(&a, &b, q) >= 0.0, "point outside the hull");
                }
            }
            // Starts at the lexicographically smallest point.
            assert_eq!(Some(&(hull[0].x, hull[0].y)), got.first());
        }
    }
}

#[test]
fn convex_hull_degenerate_inputs() {
    assert!(convex_hull(&[]).is_empty());
    let one = convex_hull(&[Point2::new(1.0, 2.0), Point2::new(1.0, 2.0)]);
    assert_eq!(one, vec![Point2::new(1.0, 2.0)]);
    let collinear: Vec<Point2<f64>> = (0..10)
        .map(|i| Point2::new(i as f64 * 0.5 - 1.0, i as f64 * -0.25))
        .rev()
        .collect();
    let h = convex_hull(&collinear);
    assert_eq!(h, vec![Point2::new(-1.0, 0.0), Point2::new(3.5, -2.25)]);
    let with_nan = [
        Point2::new(0.0, 0.0),
        Point2::new(f64::NAN, 5.0),
        Point2::new(1.0, 0.0),
        Point2::new(0.0, f64::INFINITY),
        Point2::new(0.0, 1.0),
    ];
    assert_eq!(convex_hull(&with_nan).len(), 3);
}

fn rect_points(center: Point2<f64>, angle: f64, length: f64, width: f64) -> [Point2<f64>; 4] {
    let a = Vector2::new(angle.cos(), angle.sin());
    let b = Vector2::new(-a.y, a.x);
    let (hl, hw) = (length / 2.0, width / 2.0);
    [
        center - a * hl - b * hw,
        center + a * hl - b * hw,
        center + a * hl + b * hw,
        center - a * hl + b * hw,
    ]
}

#[test]
fn min_area_rect_recovers_exact_rectangle() {
    let center = Point2::new(3.0, -2.0);
    let angle = 0.6;
    let corners = rect_points(center, angle, 4.0, 1.5);
    let mut pts = corners.to_vec();
    // Points on the sides and inside must not change the answer.
    pts.push(nalgebra::center(&corners[0], &corners[1]));
    pts.push(center);
    let r = min_area_rect(&pts).expect("rect");
    assert!((r.center - center).norm() < 1e-9);
    assert!((r.length - 4.0).abs() < 1e-9);
    assert!((r.width - 1.5).abs() < 1e-9);
    assert!((r.angle() - angle).abs() < 1e-9);
    assert!((r.area() - 6.0).abs() < 1e-9);
    assert!((r.aspect_ratio() - 4.0 / 1.5).abs() < 1e-9);
    for c in corners {
        assert!(r.corners().iter().any(|k| (k - c).norm() < 1e-9));
    }
    // The same rectangle standing up: the axis still follows the long side, sign canonical.
    let upright = rect_points(center, 0.6 + std::f64::consts::FRAC_PI_2, 1.5, 4.0);
    let r2 = min_area_rect(&upright).expect("rect");
    assert!((r2.length - 4.0).abs() < 1e-9 && (r2.width - 1.5).abs() < 1e-9);
    assert!((r2.angle() - angle).abs() < 1e-9);
}

#[test]
fn min_area_rect_of_sampled_interior() {
    // 3000 uniform samples of a 4 x 1.5 rectangle at 35 degrees. The tight rectangle of samples is
    // slightly smaller than the true one: tolerances 0.02 on the sides, 1 degree on the angle, 0.01
    // on the centre.
    let mut rng = Pcg64::seed_from_u64(8);
    let angle = deg(35.0);
    let a = Vector2::new(angle.cos(), angle.sin());
    let b = Vector2::new(-a.y, a.x);
    let center = Point2::new(-1.0, 2.5);
    let pts: Vec<Point2<f64>> = (0..3000)
        .map(|_| center + a * rng.random_range(-2.0..2.0) + b * rng.random_range(-0.75..0.75))
        .collect();
    let r = min_area_rect(&pts).expect("rect");
    assert!((r.length - 4.0).abs() < 0.02, "length {}", r.length);
    assert!((r.width - 1.5).abs() < 0.02, "width {}", r.width);
    assert!((r.angle() - angle).abs().to_degrees() < 1.0);
    assert!((r.center - center).norm() < 0.01);
    assert!(pts.iter().all(|p| r.contains(p, 1e-9)));

    let slender: Vec<Point2<f64>> = (0..2000)
        .map(|_| center + a * rng.random_range(-5.0..5.0) + b * rng.random_range(-1.0..1.0))
        .collect();
    let s = min_area_rect(&slender).expect("rect");
    assert!(s.aspect_ratio() > 3.0);
    assert!((s.aspect_ratio() - 5.0).abs() < 0.2, "{}", s.aspect_ratio());
}

#[test]
fn min_area_rect_matches_brute_force_over_hull_edges() {
    let mut rng = Pcg64::seed_from_u64(12);
    for trial in 0..60 {
        let n = 3 + trial * 3;
        let stretch = rng.random_range(0.1..5.0);
        let pts: Vec<Point2<f64>> = (0..n)
            .map(|_| {
                Point2::new(
                    rng.random_range(-1.0..1.0) * stretch,
                    rng.random_range(-1.0..1.0),
                )
            })
            .collect();
        let hull = convex_hull(&pts);
        let mut best = f64::INFINITY;
        for i in 0..hull.len() {
            let e = (hull[(i + 1) % hull.len()] - hull[i]).normalize();
            let nrm = Vector2::new(-e.y, e.x);
            let pe: Vec<f64> = hull.iter().map(|p| p.coords.dot(&e)).collect();
            let pn: Vec<f64> = hull.iter().map(|p| p.coords.dot(&nrm)).collect();
            let span = |v: &[f64]| {
                v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - v.iter().copied().fold(f64::INFINITY, f64::min)
            };
            best = best.min(span(&pe) * span(&pn));
        }
        let r = min_area_rect(&pts).expect("rect");
        assert!(
            (r.area() - best).abs() <= 1e-9 * best.max(1.0),
            "{} vs {best}",
            r.area()
        );
        assert!(r.length >= r.width);
        assert!(pts.iter().all(|p| r.contains(p, 1e-9)));
        assert!(r.axis.x > 0.0 || (r.axis.x == 0.0 && r.axis.y > 0.0));
    }
}

#[test]
fn min_area_rect_degenerate_inputs() {
    assert_eq!(min_area_rect(&[]), None);
    assert_eq!(min_area_rect(&[Point2::new(f64::NAN, 0.0)]), None);
    let single = min_area_rect(&[Point2::new(2.0, 3.0)]).expect("rect");
    assert_eq!(single.center, Point2::new(2.0, 3.0));
    assert_eq!((single.length, single.width), (0.0, 0.0));
    assert_eq!(single.aspect_ratio(), f64::INFINITY);
    let line: Vec<Point2<f64>> = (0..7)
        .map(|i| Point2::new(-(i as f64), 2.0 * i as f64))
        .collect();
    let r = min_area_rect(&line).expect("rect");
    assert_eq!(r.width, 0.0);
    assert!((r.length - 6.0 * 5f64.sqrt()).abs() < 1e-12);
    assert!((r.center - Point2::new(-3.0, 6.0)).norm() < 1e-12);
    assert_eq!(r.aspect_ratio(), f64::INFINITY);
    assert!(r.axis.x > 0.0, "canonical sign");
    assert!(line.iter().all(|p| r.contains(p, 1e-9)));
}

#[test]
fn rotated_rect_methods() {
    let r = RotatedRect {
        center: Point2::new(1.0, 1.0),
        axis: Vector2::x_axis(),
        length: 4.0,
        width: 2.0,
    };
    assert_eq!(r.area(), 8.0);
    assert_eq!(r.aspect_ratio(), 2.0);
    assert_eq!(
        r.corners(),
        [
            Point2::new(-1.0, 0.0),
            Point2::new(3.0, 0.0),
            Point2::new(3.0, 2.0),
            Point2::new(-1.0, 2.0)
        ]
    );
    assert!(r.contains(&Point2::new(3.0, 2.0), 1e-12));
    assert!(!r.contains(&Point2::new(3.1, 1.0), 0.05));
    assert!(r.contains(&Point2::new(3.1, 1.0), 0.2));
    assert!(!r.contains(&Point2::new(1.0, 2.0), -0.01));
}

/// Prints timings; run with `cargo test --release -p copa-geom --test fit -- --ignored --nocapture`.
#[test]
#[ignore = "timing only"]
fn timing_ransac_plane_300k() {
    let scene = plane_scene(300_000, 0.3, 0.002, 99);
    let start = std::time::Instant::now();
    let fit = ransac_plane(&scene.points, &RansacSettings::default()).expect("fit");
    let elapsed = start.elapsed();
    println!(
        "ransac_plane on 300k points: {elapsed:?} ({} hypotheses, {} inliers)",
        fit.iterations,
        fit.inliers.len()
    );
}
