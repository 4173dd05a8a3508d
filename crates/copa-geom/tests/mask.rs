//! Tests of `copa_geom::mask` and `copa_geom::hull::mask_min_area_rect` against brute-force
//! references on seeded random masks.

use copa_geom::GeomError;
use copa_geom::hull::mask_min_area_rect;
use copa_geom::mask::Mask;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn random_mask(rng: &mut Pcg64, w: usize, h: usize, density: f64) -> Mask {
    Mask::from_fn(w, h, |_, _| rng.random_bool(density))
}

/// Random masks of awkward sizes and densities (including empty, full, 1 x 1, 1-row and 1-column).
fn random_masks(seed: u64) -> Vec<Mask> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut out = Vec::new();
    for &(w, h) in &[
        (1, 1),
        (1, 9),
        (9, 1),
        (2, 7),
        (5, 5),
        (17, 11),
        (37, 23),
        (40, 40),
    ] {
        for &density in &[0.0, 0.1, 0.5, 0.8, 0.95, 1.0] {
            out.push(random_mask(&mut rng, w, h, density));
        }
    }
    out
}

/// Square window of half-size r, outside counts as unset.
fn brute_morph(m: &Mask, r: i64, erode: bool) -> Mask {
    Mask::from_fn(m.width(), m.height(), |u, v| {
        let mut all = true;
        let mut any = false;
        for dv in -r..=r {
            for du in -r..=r {
                let b = m.get_signed(u as i64 + du, v as i64 + dv);
                all &= b;
                any |= b;
            }
        }
        if erode { all } else { any }
    })
}

#[test]
fn erode_and_dilate_match_brute_force() {
    for m in random_masks(1) {
        for k in [3usize, 5] {
            let r = (k / 2) as i64;
            assert_eq!(m.erode(k), brute_morph(&m, r, true), "erode k={k} on {m:?}");
            assert_eq!(
                m.dilate(k),
                brute_morph(&m, r, false),
                "dilate k={k} on {m:?}"
            );
            assert_eq!(m.open(k), brute_morph(&brute_morph(&m, r, true), r, false));
            assert_eq!(m.close(k), brute_morph(&brute_morph(&m, r, false), r, true));
        }
    }
}

#[test]
fn morphology_window_sizes() {
    for m in random_masks(2).into_iter().step_by(3) {
        // k = 0 and 1 are the identity; an even k acts as k + 1.
        assert_eq!(m.erode(0), m);
        assert_eq!(m.dilate(1), m);
        assert_eq!(m.erode(4), m.erode(5));
        assert_eq!(m.dilate(2), m.dilate(3));
        // Windows larger than the image.
        assert_eq!(m.erode(21), brute_morph(&m, 10, true));
        assert_eq!(m.dilate(21), brute_morph(&m, 10, false));
    }
    // Erosion treats the outside as unset, so a full mask loses its border.
    let full = Mask::from_fn(6, 5, |_, _| true);
    let e = full.erode(3);
    assert_eq!(e.count(), 4 * 3);
    assert!(!e.get(0, 2) && e.get(1, 1) && !e.get(5, 4));
}

#[test]
fn open_removes_specks_and_close_fills_holes() {
    let block = |u: usize, v: usize| (10..30).contains(&u) && (8..24).contains(&v);
    let mut m = Mask::from_fn(40, 32, block);
    // Specks: single pixels and a 2 x 2 blob, away from the block.
    for &(u, v) in &[
        (2, 2),
        (35, 5),
        (3, 28),
        (36, 28),
        (37, 28),
        (36, 29),
        (37, 29),
    ] {
        m.set(u, v, true);
    }
    // A 1-pixel spur sticking out of the block.
    for u in 30..34 {
        m.set(u, 15, true);
    }
    let clean = Mask::from_fn(40, 32, block);
    assert_eq!(
        m.open(3),
        clean,
        "open(3) removes 1-pixel specks and the spur"
    );
    assert_eq!(m.open(5), clean);
    assert!(m.open(3).get(10, 8), "the block keeps its corners");

    let mut holed = clean.clone();
    holed.set(20, 15, false);
    holed.set(12, 10, false);
    holed.set(13, 10, false);
    assert_eq!(holed.count(), clean.count() - 3);
    assert_eq!(holed.close(3), clean, "close(3) fills 1- and 2-pixel holes");
}

#[test]
fn boundary_matches_brute_force() {
    for m in random_masks(3) {
        let b = m.boundary();
        let expect = Mask::from_fn(m.width(), m.height(), |u, v| {
            let (u, v) = (u as i64, v as i64);
            m.get_signed(u, v)
                && [(1, 0), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|(du, dv)| !m.get_signed(u + du, v + dv))
        });
        assert_eq!(b, expect);
    }
    let square = Mask::from_fn(5, 5, |u, v| (1..4).contains(&u) && (1..4).contains(&v));
    assert_eq!(square.boundary().count(), 8);
    assert!(!square.boundary().get(2, 2));
}

/// Exact squared distance to the nearest unset pixel of the image padded by an unset ring.
fn brute_dt2(m: &Mask) -> Vec<f64> {
    let (w, h) = (m.width() as i64, m.height() as i64);
    let mut out = Vec::new();
    for v in 0..h {
        for u in 0..w {
            if !m.get_signed(u, v) {
                out.push(0.0);
                continue;
            }
            let mut best = i64::MAX;
            for qv in -1..=h {
                for qu in -1..=w {
                    if !m.get_signed(qu, qv) {
                        best = best.min((qu - u).pow(2) + (qv - v).pow(2));
                    }
                }
            }
            out.push(best as f64);
        }
    }
    out
}

#[test]
fn distance_transform_matches_brute_force() {
    for m in random_masks(4) {
        let bf = brute_dt2(&m);
        let d2 = m.distance_transform_squared();
        assert_eq!(d2, bf, "squared transform on {m:?}");
        let d = m.distance_transform();
        assert_eq!(d.len(), m.width() * m.height());
        for (a, b) in d.iter().zip(&bf) {
            assert!((a - b.sqrt()).abs() < 1e-12);
        }
    }
    // A larger sparse-background case where the nearest unset pixel is far and off-axis.
    let mut rng = Pcg64::seed_from_u64(5);
    let m = random_mask(&mut rng, 60, 45, 0.995);
    assert_eq!(m.distance_transform_squared(), brute_dt2(&m));
    assert!(Mask::new(0, 0).distance_transform().is_empty());
}

#[test]
fn distance_transform_simple_values() {
    let full = Mask::from_fn(5, 3, |_, _| true);
    let d = full.distance_transform();
    assert_eq!(
        d,
        vec![
            1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0
        ]
    );
    let mut m = Mask::from_fn(9, 9, |_, _| true);
    m.set(0, 0, false);
    m.set(4, 4, false);
    let d = m.distance_transform();
    assert_eq!(d[4 * 9 + 4], 0.0);
    assert_eq!(d[3 * 9 + 3], 2f64.sqrt());
    assert_eq!(d[2 * 9 + 6], 8f64.sqrt());
}

fn disk(w: usize, h: usize, cu: f64, cv: f64, r: f64) -> Mask {
    Mask::from_fn(w, h, |u, v| {
        (u as f64 - cu).powi(2) + (v as f64 - cv).powi(2) <= r * r
    })
}

#[test]
fn deepest_point_of_disk_is_its_centre() {
    assert_eq!(
        disk(64, 48, 30.0, 25.0, 12.0).deepest_point(),
        Some((30, 25))
    );
    assert_eq!(disk(64, 48, 5.0, 40.0, 4.5).deepest_point(), Some((5, 40)));
    assert_eq!(
        Mask::from_fn(5, 5, |_, _| true).deepest_point(),
        Some((2, 2))
    );
    assert_eq!(Mask::new(10, 10).deepest_point(), None);
    assert_eq!(Mask::new(0, 3).deepest_point(), None);
}

#[test]
fn deepest_point_ties_take_the_median() {
    // A bar 3 pixels thick: the ridge is row 6, u = 11..=29, all at distance 2; the median is u = 20.
    let bar = Mask::from_fn(40, 12, |u, v| (10..31).contains(&u) && (5..8).contains(&v));
    assert_eq!(bar.deepest_point(), Some((20, 6)));
    // Two equal disks: the median of the maximal set lies between them, outside the mask; the
    // result must still be one of the two centres.
    let two = disk(80, 30, 15.0, 15.0, 8.0).or(&disk(80, 30, 60.0, 15.0, 8.0));
    let p = two.deepest_point().expect("non-empty");
    assert!(p == (15, 15) || p == (60, 15), "{p:?}");
}

#[test]
fn deepest_point_of_l_shape_lies_inside_at_maximal_depth() {
    // An L whose two arms (10 pixels thick) have the same depth everywhere along their ridges.
    let l = Mask::from_fn(60, 60, |u, v| {
        ((5..15).contains(&u) && (5..55).contains(&v))
            || ((5..55).contains(&u) && (45..55).contains(&v))
    });
    let (u, v) = l.deepest_point().expect("non-empty");
    assert!(l.get(u, v), "({u}, {v}) is outside the L");
    let d = l.distance_transform();
    let max = d.iter().copied().fold(0.0, f64::max);
    assert_eq!(d[v * 60 + u], max);
    // The bend is thicker than the arms, so the deepest pixels are there.
    assert!(
        (5..15).contains(&u) && (45..55).contains(&v),
        "({u}, {v}) not in the bend"
    );

    // The same L turned by 45 degrees and 1 pixel thin: a V with its apex at the bottom. Every pixel
    // has depth 1, so the whole V is the maximal set; its (median u, median v) = (30, 20) is the
    // empty middle of the V. The nearest V pixels are (25, 25) and (35, 25); row-major order breaks
    // the tie.
    let mut vee = Mask::new(60, 40);
    for t in 0..=20 {
        vee.set(30 - t, 30 - t, true);
        vee.set(30 + t, 30 - t, true);
    }
    assert!(!vee.get(30, 20));
    let d = vee.distance_transform();
    assert!(d.iter().all(|&x| x == 0.0 || x == 1.0));
    assert_eq!(vee.deepest_point(), Some((25, 25)));
}

#[test]
fn construction_access_and_set_operations() {
    let m = Mask::from_fn(4, 3, |u, v| (u + v) % 3 == 0);
    assert_eq!((m.width(), m.height()), (4, 3));
    assert_eq!(
        m.pixels().collect::<Vec<_>>(),
        vec![(0, 0), (3, 0), (2, 1), (1, 2)]
    );
    assert_eq!(m.count(), 4);
    assert!(!m.is_empty());
    assert!(!m.get(4, 0) && !m.get(0, 3) && !m.get(usize::MAX, usize::MAX));
    assert_eq!(m.bounding_box(), Some((0, 0, 3, 2)));
    assert_eq!(Mask::new(3, 3).bounding_box(), None);
    assert!(Mask::new(3, 3).is_empty());

    let mut s = Mask::new(4, 3);
    s.set(1, 2, true);
    s.set(9, 9, true); // ignored
    assert_eq!(s.count(), 1);
    assert!(s.data()[2 * 4 + 1]);
    assert_eq!(Mask::from_vec(4, 3, s.data().to_vec()), Ok(s.clone()));
    assert!(matches!(
        Mask::from_vec(4, 3, vec![false; 11]),
        Err(GeomError::SizeMismatch { .. })
    ));
    assert!(matches!(
        Mask::from_vec(usize::MAX, 2, vec![]),
        Err(GeomError::SizeMismatch { .. })
    ));

    let a = Mask::from_fn(5, 4, |u, _| u < 3);
    let b = Mask::from_fn(5, 4, |_, v| v < 2);
    assert_eq!(a.and(&b).count(), 6);
    assert_eq!(a.or(&b).count(), 12 + 4);
    assert_eq!(a.not().count(), 8);
    assert_eq!(a.not().not(), a);
    // Size mismatch: the result has self's size, other's outside counts as unset.
    let small = Mask::from_fn(2, 2, |_, _| true);
    assert_eq!(a.and(&small).count(), 4);
    assert_eq!(a.or(&small).count(), 12);
    assert_eq!(small.or(&a), small);
    assert!(matches!(
        a.try_and(&small),
        Err(GeomError::SizeMismatch { .. })
    ));
    assert!(matches!(
        a.try_or(&small),
        Err(GeomError::SizeMismatch { .. })
    ));
    assert_eq!(a.try_and(&b), Ok(a.and(&b)));
}

#[test]
fn mask_min_area_rect_uses_pixel_squares() {
    let mut line = Mask::new(20, 10);
    for u in 3..13 {
        line.set(u, 4, true);
    }
    let r = mask_min_area_rect(&line).expect("non-empty");
    assert!((r.length - 10.0).abs() < 1e-12 && (r.width - 1.0).abs() < 1e-12);
    assert!((r.center.x - 7.5).abs() < 1e-12 && (r.center.y - 4.0).abs() < 1e-12);
    assert!(r.axis.y.abs() < 1e-12);

    let mut single = Mask::new(5, 5);
    single.set(2, 3, true);
    let r = mask_min_area_rect(&single).expect("non-empty");
    assert!((r.area() - 1.0).abs() < 1e-12);
    assert!((r.center.x - 2.0).abs() < 1e-12 && (r.center.y - 3.0).abs() < 1e-12);

    let column = Mask::from_fn(8, 30, |u, v| u == 6 && (2..27).contains(&v));
    let r = mask_min_area_rect(&column).expect("non-empty");
    assert!((r.length - 25.0).abs() < 1e-12 && (r.width - 1.0).abs() < 1e-12);
    assert!(r.aspect_ratio() > 3.0);

    assert_eq!(mask_min_area_rect(&Mask::new(4, 4)), None);
    assert_eq!(mask_min_area_rect(&Mask::new(0, 0)), None);

    // A rasterised rectangle 40 x 10 at 30 degrees: sides within 1.5 pixels, angle within 2 degrees.
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let rot = Mask::from_fn(80, 60, |u, v| {
        let (x, y) = (u as f64 - 40.0, v as f64 - 30.0);
        (x * c + y * s).abs() <= 20.0 && (-x * s + y * c).abs() <= 5.0
    });
    let r = mask_min_area_rect(&rot).expect("non-empty");
    assert!((r.length - 40.0).abs() < 1.5, "length {}", r.length);
    assert!((r.width - 10.0).abs() < 1.5, "width {}", r.width);
    assert!(
        (r.angle().to_degrees() - 30.0).abs() < 2.0,
        "angle {}",
        r.angle().to_degrees()
    );
}

/// Prints timings; run with `cargo test --release -p copa-geom --test mask -- --ignored --nocapture`.
#[test]
#[ignore = "timing only"]
fn timing_open5_640x480() {
    let mut rng = Pcg64::seed_from_u64(1);
    let m = Mask::from_fn(640, 480, |u, v| {
        let blob = (u as f64 - 320.0).powi(2) + (v as f64 - 240.0).powi(2) < 150.0f64.powi(2);
        blob ^ rng.random_bool(0.02)
    });
    let start = std::time::Instant::now();
    let opened = m.open(5);
    let t_open = start.elapsed();
    let start = std::time::Instant::now();
    let d = m.distance_transform();
    let t_dt = start.elapsed();
    let start = std::time::Instant::now();
    let deepest = m.deepest_point();
    let t_deep = start.elapsed();
    println!(
        "open(5) 640x480: {t_open:?} ({} px kept); distance_transform: {t_dt:?} (max {:.1}); deepest_point: {t_deep:?} {deepest:?}",
        opened.count(),
        d.iter().copied().fold(0.0, f64::max)
    );
}

/// The deepest point and bounding box by the definitions, on the whole image.
fn reference_deepest(m: &Mask) -> Option<(usize, usize)> {
    let d = m.distance_transform_squared();
    let max = d.iter().copied().fold(0.0f64, f64::max);
    if max <= 0.0 {
        return None;
    }
    let w = m.width();
    let best: Vec<(usize, usize)> = (0..d.len())
        .filter(|&i| d[i] == max)
        .map(|i| (i % w, i / w))
        .collect();
    let median = |mut xs: Vec<usize>| -> f64 {
        xs.sort_unstable();
        let k = xs.len() / 2;
        if xs.len() % 2 == 1 {
            xs[k] as f64
        } else {
            (xs[k - 1] + xs[k]) as f64 / 2.0
        }
    };
    let (mu, mv) = (
        median(best.iter().map(|p| p.0).collect()),
        median(best.iter().map(|p| p.1).collect()),
    );
    let mut pick = None;
    let mut pick_d = f64::INFINITY;
    for &(u, v) in &best {
        let dd = (u as f64 - mu).powi(2) + (v as f64 - mv).powi(2);
        if dd < pick_d {
            pick_d = dd;
            pick = Some((u, v));
        }
    }
    pick
}

#[test]
fn deepest_point_and_bounding_box_match_their_definitions_on_random_masks() {
    let mut rng = Pcg64::seed_from_u64(11);
    for seed in 0..4 {
        for m in random_masks(seed) {
            assert_eq!(m.deepest_point(), reference_deepest(&m));
            let px: Vec<(usize, usize)> = m.pixels().collect();
            let bb = (!px.is_empty()).then(|| {
                (
                    px.iter().map(|p| p.0).min().unwrap_or(0),
                    px.iter().map(|p| p.1).min().unwrap_or(0),
                    px.iter().map(|p| p.0).max().unwrap_or(0),
                    px.iter().map(|p| p.1).max().unwrap_or(0),
                )
            });
            assert_eq!(m.bounding_box(), bb);
        }
    }
    // Small blobs away from the border, where the box is much smaller than the image.
    for _ in 0..50 {
        let (cu, cv) = (rng.random_range(5..55), rng.random_range(5..35));
        let m = Mask::from_fn(60, 40, |u, v| {
            u.abs_diff(cu) <= 4 && v.abs_diff(cv) <= 3 && rng.random_bool(0.8)
        });
        assert_eq!(m.deepest_point(), reference_deepest(&m));
    }
}
