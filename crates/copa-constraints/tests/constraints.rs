//! The constraint language, the losses and their Jacobians, the solvers and the actions.

use std::path::PathBuf;

use copa_constraints::{
    Action, ConstraintKind, ConstraintSet, Direction, Element, Elements, Error, Gripper,
    LmSettings, Owner, Problem, RuleTask, SolveStatus, Solver, Term, parse_json, parse_text,
    pose_sequence, schema, to_json,
};
use copa_geom::lie::se3;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn scene() -> Elements {
    Elements::new(vec![
        Element::vector("1", [0.30, -0.20, 0.10], [0.45, -0.20, 0.10])
            .expect("vector")
            .owned_by(Owner::Grasped),
        Element::vector("2", [0.47, -0.22, 0.10], [0.47, -0.18, 0.10])
            .expect("vector")
            .owned_by(Owner::Grasped),
        Element::vector("3", [0.60, 0.10, 0.07], [0.60, 0.10, 0.12])
            .expect("vector")
            .owned_by(Owner::Scene),
        Element::surface("4", [0.60, -0.10, 0.15], [0.0, 0.0, 1.0])
            .expect("surface")
            .owned_by(Owner::Scene),
        Element::surface("5", [0.40, -0.20, 0.12], [0.0, 1.0, 0.0])
            .expect("surface")
            .owned_by(Owner::Grasped),
        Element::point("6", [0.50, 0.00, 0.20]).expect("point"),
    ])
    .expect("unique ids")
}

/// One sentence of every form, in canonical wording.
const EVERY_FORM: &str = "<Start Constraint>
1. Vector 2 and Vector 3 are on the same line, with the opposite direction.
2. Vector 1 and Vector 3 are on the same line, with the same direction.
3. The target position of Point 2 is 5 cm along Vector 3 from Point 3's current position.
4. Vector 1 is parallel to the table surface.
5. Surface 5 is parallel to the table surface.
6. Vector 1 is perpendicular to the table surface.
7. Vector 1 is perpendicular to the table surface, pointing upward.
8. Vector 2 is perpendicular to the table surface, pointing downward.
9. Point 2 is 12.5 cm above the table surface.
10. Point 2 is at least 3 cm above the table surface.
11. Vector 1 is parallel to Vector 3.
12. Vector 1 is perpendicular to Vector 3.
13. Vector 1 is at 30 degrees to Vector 3.
14. Point 1 is 4 cm from Point 6.
15. Point 1 is on the plane of Surface 4.
16. Point 1 is inside the box from (30, -40, 0) cm to (80, 40, 50) cm.
17. Keep the current orientation.
18. Rotate at most 45 degrees.
19. Vector 1 is parallel to the table surface [weight 2.5].
<End Constraint>
<Start Subsequent Actions>
1. Move down 6 cm.
2. Move up 1.5 cm.
3. Move left 2 cm.
4. Move right 2 cm.
5. Move forward 3 cm.
6. Move backward 10 cm.
7. Rotate the end-effector 180 degrees.
8. Tilt the end-effector 100 degrees to the left.
9. Tilt the end-effector 30 degrees forward.
10. Open the gripper.
11. Close the gripper.
<End Subsequent Actions>
";

#[test]
fn every_form_parses_and_prints_back_to_its_canonical_sentence() {
    let set = parse_text(EVERY_FORM).expect("parses");
    assert_eq!(set.constraints.len(), 19);
    assert_eq!(set.actions.len(), 11);
    for (c, line) in set.constraints.iter().zip(EVERY_FORM.lines().skip(1)) {
        let written = line.split_once(". ").expect("numbered").1;
        assert_eq!(c.sentence(), written, "canonical sentence");
        assert_eq!(c.source.as_ref().expect("source").text, line);
    }
    for (a, line) in set.actions.iter().zip(EVERY_FORM.lines().skip(22)) {
        assert_eq!(a.to_string(), line.split_once(". ").expect("numbered").1);
    }
    assert_eq!(set.to_text(), EVERY_FORM);
    let back = parse_text(&set.to_text()).expect("round trip");
    assert!(back.same_as(&set));
    // metres and radians inside
    match &set.constraints[8].kind {
        ConstraintKind::AboveTable { height, .. } => assert!((height - 0.125).abs() < 1e-15),
        k => panic!("wrong kind {k:?}"),
    }
    match &set.constraints[12].kind {
        ConstraintKind::VectorsAngle { angle, .. } => {
            assert!((angle - 30f64.to_radians()).abs() < 1e-15)
        }
        k => panic!("wrong kind {k:?}"),
    }
    assert_eq!(set.constraints[18].weight, 2.5);
    assert_eq!(
        set.actions[6],
        Action::Rotate {
            angle: std::f64::consts::PI
        }
    );
    match &set.actions[7] {
        Action::Tilt { direction, angle } => {
            assert_eq!(*direction, Direction::Left);
            assert!((angle - 100f64.to_radians()).abs() < 1e-15);
        }
        a => panic!("wrong action {a:?}"),
    }
}

#[test]
fn json_form_round_trips_and_matches_the_text_form() {
    let set = parse_text(EVERY_FORM).expect("parses");
    let json = to_json(&set);
    let back = parse_json(&json.to_string()).expect("JSON parses");
    assert!(back.same_as(&set), "{}", back.to_text());
}

#[test]
fn tolerant_of_case_numbering_punctuation_and_prose() {
    let text = "Let me think. The hammer must hit the nail.\n\
        Here are the constraints:\n\
        **<start constraints>**\n\
        \n\
        1) vector 2 AND vector 3 are on the same line, with the opposite direction\n\
        - The target position of point 2 is 5cm along Vector 3 from Point 3\u{2019}s current position!\n\
        (3) `Vector 1 is parallel to the table surface`;\n\
        <END CONSTRAINT>\n\
        After that:\n\
        <Start Subsequent Actions>\n\
        1. Move vertically down 6 cm.\n\
        2. End-effector rotates 90 degrees.\n\
        <End Subsequent Actions>\nGood luck.";
    let set = parse_text(text).expect("tolerant parse");
    let canonical = parse_text(
        "<Start Constraint>\n\
        Vector 2 and Vector 3 are on the same line, with the opposite direction.\n\
        The target position of Point 2 is 5 cm along Vector 3 from Point 3's current position.\n\
        Vector 1 is parallel to the table surface.\n\
        <End Constraint>\n<Start Subsequent Actions>\nMove down 6 cm.\nRotate the end-effector 90 degrees.\n<End Subsequent Actions>",
    )
    .expect("canonical");
    assert!(set.same_as(&canonical), "{}", set.to_text());
    assert_eq!(set.constraints[0].source.as_ref().expect("source").line, 5);
}

#[test]
fn parse_errors_name_the_line_the_sentence_and_the_reason() {
    assert!(matches!(
        parse_text("no blocks here"),
        Err(Error::MissingBlock { .. })
    ));
    assert!(matches!(
        parse_text("<Start Constraint>\nVector 1 is parallel to the table surface.\n"),
        Err(Error::MissingBlock { .. })
    ));
    assert_eq!(
        parse_text("x\n<Start Constraint>\n\n<End Constraint>"),
        Err(Error::EmptyBlock {
            line: 2,
            block: "constraint".into()
        })
    );
    match parse_text(
        "<Start Constraint>\nVector 1 is parallel.\nVector 1 flies away.\n<End Constraint>",
    ) {
        Err(Error::UnknownSentence { line, sentence, .. }) => {
            assert_eq!(line, 2);
            assert_eq!(sentence, "Vector 1 is parallel");
        }
        r => panic!("unexpected {r:?}"),
    }
    match parse_text(
        "<Start Constraint>\n1. Surface 3 and Vector 1 are on the same line, with the same direction.\n<End Constraint>",
    ) {
        Err(e @ Error::WrongKind { .. }) => {
            assert!(e.to_string().contains("Surface 3 used as a vector"), "{e}")
        }
        r => panic!("unexpected {r:?}"),
    }
    assert!(matches!(
        parse_text(
            "<Start Constraint>\nPoint 1 is 5 cm above the table surface [weight -1].\n<End Constraint>"
        ),
        Err(Error::BadValue { .. })
    ));
    assert!(matches!(
        parse_text(
            "<Start Constraint>\nPoint 1 is NaN cm above the table surface.\n<End Constraint>"
        ),
        Err(Error::UnknownSentence { .. })
    ));
    assert!(matches!(
        parse_text(
            "<Start Constraint>\nKeep the current orientation.\n<End Constraint>\n<Start Subsequent Actions>\nFly.\n<End Subsequent Actions>"
        ),
        Err(Error::UnknownSentence { line: 5, .. })
    ));
}

#[test]
fn binding_errors_name_the_element_and_its_kind() {
    let el = scene();
    let bind = |text: &str| Problem::new(&parse_text(text).expect("parses"), &el);
    match bind("<Start Constraint>\nVector 9 is parallel to the table surface.\n<End Constraint>") {
        Err(Error::UnknownElement { line, id, .. }) => assert_eq!((line, id.as_str()), (2, "9")),
        r => panic!("unexpected {r:?}"),
    }
    match bind("<Start Constraint>\nVector 5 is parallel to the table surface.\n<End Constraint>") {
        Err(e @ Error::WrongKind { .. }) => {
            assert!(e.to_string().contains("Surface 5 used as a vector"), "{e}")
        }
        r => panic!("unexpected {r:?}"),
    }
    match bind("<Start Constraint>\nPoint 1 is on the plane of Surface 3.\n<End Constraint>") {
        Err(e @ Error::WrongKind { .. }) => {
            assert!(e.to_string().contains("Vector 3 used as a surface"), "{e}")
        }
        r => panic!("unexpected {r:?}"),
    }
    assert!(matches!(
        bind("<Start Constraint>\nPoint 4 is 5 cm above the table surface.\n<End Constraint>"),
        Err(Error::StaticSubject { .. })
    ));
}

#[test]
fn bad_elements_are_clear_errors() {
    assert!(matches!(
        Element::point("1", [f64::NAN, 0.0, 0.0]),
        Err(Error::BadValue { .. })
    ));
    assert!(matches!(
        Element::vector("1", [0.1, 0.2, 0.3], [0.1, 0.2, 0.3]),
        Err(Error::ZeroDirection { .. })
    ));
    assert!(matches!(
        Element::surface("1", [0.1, 0.2, 0.3], [0.0, 0.0, 0.0]),
        Err(Error::ZeroDirection { .. })
    ));
    assert!(matches!(
        Element::point("a b", [0.0; 3]),
        Err(Error::BadValue { .. })
    ));
    let dup = Elements::new(vec![
        Element::point("1", [0.0; 3]).expect("point"),
        Element::point("1", [1.0; 3]).expect("point"),
    ]);
    assert_eq!(dup, Err(Error::DuplicateId { id: "1".into() }));
    let json =
        r#"{"elements": [{"id": "1", "kind": "vector", "tail": [0, 0, 0], "tip": [0, 0, 0]}]}"#;
    assert!(matches!(
        Elements::from_json(json),
        Err(Error::ZeroDirection { .. })
    ));
    let json = r#"{"elements": [{"id": "1", "kind": "point", "point": [0, 0]}]}"#;
    assert!(matches!(
        Elements::from_json(json),
        Err(Error::Json { line: 1, .. })
    ));
    let json = r#"{"elements": [], "tabel": {}}"#;
    assert!(matches!(Elements::from_json(json), Err(Error::Json { .. })));
}

#[test]
fn elements_json_round_trips() {
    let el = scene()
        .with_table([0.4, 0.0, 0.05], [0.0, 0.0, 2.0])
        .expect("table")
        .with_hand(Isometry3::new(
            Vector3::new(0.4, 0.1, 0.3),
            Vector3::new(3.0, 0.0, 0.0),
        ));
    let back = Elements::from_json(&el.to_json().to_string()).expect("reads back");
    assert_eq!(back.len(), el.len());
    assert_eq!(back.table, el.table);
    assert!((back.table.normal.norm() - 1.0).abs() < 1e-15);
    for (a, b) in back.iter().zip(el.iter()) {
        assert_eq!(a.id, b.id);
        assert_eq!(a.owner, b.owner);
        assert!((a.shape.point() - b.shape.point()).norm() < 1e-15);
    }
    let (ang, dist) = se3::distance(&back.hand, &el.hand);
    assert!(ang < 1e-12 && dist < 1e-15);
}

fn random_pose(rng: &mut Pcg64, max_angle: f64, max_shift: f64) -> Isometry3<f64> {
    let axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    );
    let axis = if axis.norm() < 1e-3 {
        Vector3::z()
    } else {
        axis.normalize()
    };
    let t = Vector3::new(
        rng.random_range(-max_shift..max_shift),
        rng.random_range(-max_shift..max_shift),
        rng.random_range(-max_shift..max_shift),
    );
    Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..max_angle)),
    )
}

#[test]
fn analytic_jacobians_match_finite_differences() {
    let el = scene();
    let set = parse_text(EVERY_FORM).expect("parses");
    // the point-distance constraint with distance 0 uses the vector form
    let mut extra = set.clone();
    extra.constraints.push(
        parse_text("<Start Constraint>\nPoint 1 is 0 cm from Point 6.\n<End Constraint>")
            .expect("parses")
            .constraints[0]
            .clone(),
    );
    let p = Problem::new(&extra, &el).expect("binds");
    let mut rng = Pcg64::seed_from_u64(7);
    let h = 1e-6;
    for trial in 0..25 {
        let t = random_pose(&mut rng, 2.5, 0.3);
        let r0 = p.residual_vector(&t);
        let j = p.jacobian_rows(&t);
        assert_eq!(j.len(), r0.len());
        for k in 0..6 {
            let mut d = Vector6::zeros();
            d[k] = h;
            let rp = p.residual_vector(&(se3::exp(&d) * t));
            let rm = p.residual_vector(&(se3::exp(&-d) * t));
            for (row, (a, b)) in rp.iter().zip(&rm).enumerate() {
                let fd = (a - b) / (2.0 * h);
                // hinge terms are not differentiable exactly at their kink; skip rows that
                // change activity inside the stencil
                let kink = (a.abs() < 1e-9) != (b.abs() < 1e-9);
                if !kink {
                    assert!(
                        (fd - j[row][k]).abs() < 1e-5 * (1.0 + fd.abs()),
                        "trial {trial} row {row} column {k}: fd {fd} analytic {}",
                        j[row][k]
                    );
                }
            }
        }
    }
}

/// A feasible random problem: elements on the grasped object, constraints made true by a
/// random transform.
fn feasible_problem(rng: &mut Pcg64) -> (Problem, Isometry3<f64>) {
    let truth = random_pose(rng, 2.0, 0.2);
    let mut rp = || {
        Point3::new(
            rng.random_range(0.3..0.7),
            rng.random_range(-0.3..0.3),
            rng.random_range(0.08..0.3),
        )
    };
    let a_tail = rp();
    let a_dir = Vector3::new(0.13, -0.05, 0.02).normalize();
    let a_tip = a_tail + a_dir * 0.15;
    let moved_tip = truth * a_tip;
    let moved_dir = truth.rotation * a_dir;
    let c = rp();
    let table_h = 0.07;
    let height = moved_tip.z - table_h;
    let ofs = 0.04;
    let els = Elements::new(vec![
        Element::vector("1", a_tail.coords.into(), a_tip.coords.into())
            .expect("v")
            .owned_by(Owner::Grasped),
        // a static vector on the moved line, pointing the opposite way
        Element::vector(
            "2",
            (moved_tip + moved_dir * 0.2).coords.into(),
            (moved_tip + moved_dir * 0.1).coords.into(),
        )
        .expect("v")
        .owned_by(Owner::Scene),
        Element::point("3", (moved_tip.coords - moved_dir * ofs).into()).expect("p"),
        Element::point("4", c.coords.into()).expect("p"),
    ])
    .expect("ids");
    let dist = (moved_tip - c).norm();
    // along the static vector 2, which points against the moved vector 1
    let text = format!(
        "<Start Constraint>\n\
         Vector 1 and Vector 2 are on the same line, with the opposite direction.\n\
         Point 1 is {} cm above the table surface.\n\
         The target position of Point 1 is {} cm along Vector 2 from Point 3's current position.\n\
         Point 1 is {} cm from Point 4.\n\
         <End Constraint>",
        height * 100.0,
        -ofs * 100.0,
        dist * 100.0
    );
    let set = parse_text(&text).expect("parses");
    (Problem::new(&set, &els).expect("binds"), truth)
}

#[test]
fn solver_converges_on_seeded_feasible_problems() {
    let solver = Solver::new(LmSettings::default()).expect("settings");
    let mut rng = Pcg64::seed_from_u64(11);
    for i in 0..200 {
        let (p, truth) = feasible_problem(&mut rng);
        assert!(
            p.paper_loss(&truth) < 1e-9,
            "problem {i} is feasible by construction"
        );
        let r = solver.solve(&p);
        assert_eq!(r.status, SolveStatus::Converged, "problem {i}: {r:?}");
        assert!(r.loss <= 1e-6);
        assert_eq!(r.residuals.len(), 4);
        for res in &r.residuals {
            assert!(res.loss < 1e-6);
            assert!(res.position_m.unwrap_or(0.0) < 1e-6);
            assert!(res.angle_rad.unwrap_or(0.0) < 1e-5);
        }
    }
}

fn single(text: &str, el: &Elements) -> Problem {
    let set = parse_text(&format!("<Start Constraint>\n{text}\n<End Constraint>")).expect("parses");
    Problem::new(&set, el).expect("binds")
}

#[test]
fn free_degrees_of_freedom_end_at_the_smallest_motion() {
    let el = scene();
    let solver = Solver::new(LmSettings::default()).expect("settings");
    // Point 2 is at z = 0.10, 3 cm above the table: raising it to 8 cm is a pure 5 cm lift.
    let r = solver.solve(&single("Point 2 is 8 cm above the table surface.", &el));
    assert!(r.converged());
    let (angle, dist) = se3::distance(&Isometry3::identity(), &r.transform);
    assert!(angle < 1e-6, "no rotation needed, got {angle}");
    assert!((dist - 0.05).abs() < 1e-6, "a 5 cm lift, got {dist}");
    assert!(r.transform.translation.vector.xy().norm() < 1e-6);
    // a constraint that already holds leaves the object where it is
    let r = solver.solve(&single("Vector 1 is parallel to the table surface.", &el));
    assert!(r.converged());
    assert!(se3::log(&r.transform).norm() < 1e-9);
}

#[test]
fn opposite_direction_from_the_aligned_start_needs_and_gets_a_restart() {
    // vector 1 points +x; the static vector 7 also points +x: at the identity the opposite-direction
    // loss is at its maximum and the gradient vanishes
    let mut els: Vec<Element> = scene().iter().cloned().collect();
    els.push(
        Element::vector("7", [0.3, 0.3, 0.1], [0.5, 0.3, 0.1])
            .expect("v")
            .owned_by(Owner::Scene),
    );
    let el = Elements::new(els).expect("ids");
    let p = single(
        "Vector 1 and Vector 7 are on the same line, with the opposite direction.",
        &el,
    );
    let r = Solver::new(LmSettings::default())
        .expect("settings")
        .solve(&p);
    assert!(r.converged(), "{r:?}");
    assert!(r.starts > 1);
    let no_restart = Solver::new(LmSettings {
        multi_start: false,
        ..LmSettings::default()
    })
    .expect("settings")
    .solve(&p);
    assert!(!no_restart.converged());
}

#[test]
fn contradictory_constraints_are_reported_infeasible_with_their_residuals() {
    let el = scene();
    let set = parse_text(
        "<Start Constraint>\n\
         Point 2 is 10 cm above the table surface.\n\
         Point 2 is 20 cm above the table surface.\n\
         <End Constraint>",
    )
    .expect("parses");
    let p = Problem::new(&set, &el).expect("binds");
    let r = Solver::new(LmSettings::default())
        .expect("settings")
        .solve(&p);
    match r.status {
        SolveStatus::Infeasible { loss, tolerance } => {
            assert!(loss > tolerance);
            // the sum of norms cannot go below the 10 cm gap
            assert!((loss - 0.10).abs() < 1e-6, "loss {loss}");
        }
        s => panic!("unexpected {s:?}"),
    }
    let sum: f64 = r
        .residuals
        .iter()
        .map(|x| x.position_m.expect("metres"))
        .sum();
    assert!((sum - 0.10).abs() < 1e-6);
}

#[test]
fn bounded_solver_keeps_inequalities_hard() {
    let el = scene();
    let solver = Solver::new(LmSettings::default()).expect("settings");
    let set = parse_text(
        "<Start Constraint>\n\
         Vector 2 is perpendicular to the table surface, pointing downward.\n\
         Point 2 is at least 10 cm above the table surface.\n\
         Point 2 is inside the box from (40, -30, 0) cm to (55, -10, 40) cm.\n\
         Rotate at most 100 degrees.\n\
         <End Constraint>",
    )
    .expect("parses");
    let p = Problem::new(&set, &el).expect("binds");
    for r in [solver.solve_bounded(&p), solver.solve(&p)] {
        assert!(r.converged(), "{r:?}");
        let tip = r.transform * Point3::new(0.47, -0.18, 0.10);
        assert!(tip.z >= 0.07 + 0.10 - 1e-6, "height {}", tip.z);
        assert!((0.40 - 1e-6..=0.55 + 1e-6).contains(&tip.x));
        assert!((-0.30 - 1e-6..=-0.10 + 1e-6).contains(&tip.y));
        assert!(se3::log(&r.transform).fixed_rows::<3>(0).norm() <= 100f64.to_radians() + 1e-6);
        let dir = r.transform.rotation * Vector3::new(0.0, 1.0, 0.0);
        assert!((dir + Vector3::z()).norm() < 1e-3);
    }
    // an inequality that cannot hold together with an equality
    let set = parse_text(
        "<Start Constraint>\nPoint 2 is 5 cm above the table surface.\nPoint 2 is at least 10 cm above the table surface.\n<End Constraint>",
    )
    .expect("parses");
    let r = solver.solve_bounded(&Problem::new(&set, &el).expect("binds"));
    assert!(matches!(r.status, SolveStatus::Infeasible { .. }), "{r:?}");
}

#[test]
fn settings_are_validated() {
    assert!(matches!(
        Solver::new(LmSettings {
            tolerance: 0.0,
            ..LmSettings::default()
        }),
        Err(Error::BadSetting { .. })
    ));
    assert!(matches!(
        Solver::new(LmSettings {
            regularization: f64::NAN,
            ..LmSettings::default()
        }),
        Err(Error::BadSetting { .. })
    ));
}

#[test]
fn actions_make_the_pose_sequence() {
    let start = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.3),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let set = parse_text(
        "<Start Constraint>\nKeep the current orientation.\n<End Constraint>\n<Start Subsequent Actions>\n\
         Move down 6 cm.\nMove forward 2 cm.\nMove left 1 cm.\nRotate the end-effector 90 degrees.\nOpen the gripper.\n<End Subsequent Actions>",
    )
    .expect("parses");
    let poses = pose_sequence(&start, &set.actions);
    assert_eq!(poses.len(), 6);
    assert_eq!(poses[0].world_from_hand, start);
    assert_eq!(poses[0].gripper, Gripper::Closed);
    let p = |i: usize| poses[i].world_from_hand.translation.vector;
    assert!((p(1) - Vector3::new(0.5, 0.0, 0.24)).norm() < 1e-12);
    // the hand's approach axis points down, so forward is down too
    assert!((p(2) - Vector3::new(0.5, 0.0, 0.22)).norm() < 1e-12);
    assert!((p(3) - Vector3::new(0.5, 0.01, 0.22)).norm() < 1e-12);
    let z = |i: usize| poses[i].world_from_hand.rotation * Vector3::z();
    let x = |i: usize| poses[i].world_from_hand.rotation * Vector3::x();
    assert!(
        (z(4) - z(3)).norm() < 1e-12,
        "rolling keeps the approach axis"
    );
    assert!((x(4).dot(&x(3))).abs() < 1e-12, "a quarter turn");
    assert_eq!(poses[5].gripper, Gripper::Open);
    assert_eq!(poses[5].world_from_hand, poses[4].world_from_hand);
    assert_eq!(
        Direction::Backward.vector(&start),
        -(start.rotation * Vector3::z())
    );
}

#[test]
fn tilts_lower_the_named_side_about_the_tcp() {
    // A hand pointing straight down, its closing axis along world y.
    let down = Isometry3::from_parts(
        Translation3::new(0.45, -0.1, 0.2),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let tilt = |text: &str, from: &Isometry3<f64>| {
        let set = parse_text(&format!(
            "<Start Constraint>\nKeep the current orientation.\n<End Constraint>\n\
             <Start Subsequent Actions>\n{text}\n<End Subsequent Actions>"
        ))
        .unwrap_or_else(|e| panic!("{text}: {e}"));
        assert_eq!(set.actions.len(), 1, "{text}");
        pose_sequence(from, &set.actions)[1].world_from_hand
    };
    let approach = |p: &Isometry3<f64>| p.rotation * Vector3::z();
    // A point of the held object on the hand's left (+y) side, 5 cm from the TCP.
    let left_side = |p: &Isometry3<f64>, q: &Isometry3<f64>| {
        let local = p.inverse_transform_point(&(p.translation.vector + Vector3::y() * 0.05).into());
        q.transform_point(&local)
    };
    for text in [
        "Tilt the end-effector 90 degrees to the left.",
        "tilt left 90 degrees",
        "Tilt 90 degrees to the left",
        "tilt the gripper 90 degrees left",
    ] {
        let p = tilt(text, &down);
        assert!(
            (p.translation.vector - down.translation.vector).norm() < 1e-12,
            "{text}: the TCP stays"
        );
        assert!(
            (approach(&p) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12,
            "{text}: {}",
            approach(&p)
        );
        let s = left_side(&down, &p);
        assert!(
            (s.coords - Vector3::new(0.45, -0.1, 0.15)).norm() < 1e-12,
            "{text}: the left side is below the TCP"
        );
    }
    // Right is the mirror image.
    let p = tilt("Tilt the end-effector 90 degrees to the right.", &down);
    assert!((approach(&p) - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    // Forward for a hand pointing down is away from the robot (+x): that side goes down.
    let p = tilt("tilt forward 30 degrees", &down);
    let a = approach(&p);
    assert!(
        (a - Vector3::new(-30f64.to_radians().sin(), 0.0, -30f64.to_radians().cos())).norm()
            < 1e-12,
        "{a}"
    );
    // For a hand pointing along +y and tipped down 45 degrees, forward is +y laid flat.
    let slanted = Isometry3::from_parts(
        Translation3::new(0.4, 0.0, 0.2),
        UnitQuaternion::face_towards(&Vector3::new(0.0, 1.0, -1.0), &Vector3::z()),
    );
    let p = tilt("tilt forward 10 degrees", &slanted);
    let before = approach(&slanted);
    let after = approach(&p);
    assert!(
        after.z < before.z - 0.05,
        "the approach dips further: {before} -> {after}"
    );
    assert!(after.x.abs() < 1e-12, "the turn is about world x: {after}");
    // A hand closing 35 degrees off the forward direction tips the object along its closing
    // axis (a turn about the axis across the fingers, which they hold firmly).
    let askew = Isometry3::from_parts(
        Translation3::new(0.45, 0.0, 0.2),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 55f64.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let closing = askew.rotation * Vector3::y();
    assert!(
        (closing.x - 35f64.to_radians().cos()).abs() < 1e-12,
        "{closing}"
    );
    let p = tilt("tilt forward 90 degrees", &askew);
    let toward = closing * closing.x.signum();
    assert!(
        (approach(&p) + toward).norm() < 1e-12,
        "the fingers end pointing back along the closing axis: {}",
        approach(&p)
    );
    assert!(
        (p.rotation * Vector3::y()).z.abs() > 1.0 - 1e-12,
        "the closing axis is turned upright, not twisted"
    );
    // Closing across the named direction, the tilt is exactly toward it (the hand pointing down
    // with its fingers closing along y, tilted left, was checked above).
    // Up and down are not tilts; the JSON form says which field is wrong.
    let err = parse_text(
        "<Start Constraint>\nKeep the current orientation.\n<End Constraint>\n\
         <Start Subsequent Actions>\nTilt up 30 degrees.\n<End Subsequent Actions>",
    )
    .expect_err("an up tilt");
    assert!(err.to_string().contains("not up or down"), "{err}");
    let json = r#"{"constraints": [{"type": "keep_orientation", "weight": 1}], "subsequent_actions": [{"type": "tilt", "direction": "down", "angle_degrees": 30}]}"#;
    let err = parse_json(json).expect_err("a down tilt");
    assert!(err.to_string().contains("direction"), "{err}");
}

#[test]
fn rule_based_formats_of_the_ablation() {
    assert_eq!(
        RuleTask::parse("Hammer the nail."),
        Ok(RuleTask::Hammer {
            target: "nail".into()
        })
    );
    assert_eq!(
        RuleTask::parse("press the button with the stick"),
        Ok(RuleTask::Press {
            target: "button".into(),
            tool: "stick".into()
        })
    );
    assert_eq!(
        RuleTask::parse("Open the drawer."),
        Ok(RuleTask::Open {
            target: "drawer".into()
        })
    );
    assert_eq!(
        RuleTask::parse("Pour water from the kettle to the cup."),
        Ok(RuleTask::Pour {
            from: "kettle".into(),
            to: "cup".into()
        })
    );
    assert_eq!(
        RuleTask::parse("Put the spoon into the cup."),
        Ok(RuleTask::Put {
            object: "spoon".into(),
            into: "cup".into()
        })
    );
    assert!(matches!(
        RuleTask::parse("Dance."),
        Err(Error::UnknownInstruction { .. })
    ));
    assert!(matches!(
        RuleTask::parse("Press the button"),
        Err(Error::UnknownInstruction { .. })
    ));

    let hand = Isometry3::translation(0.4, 0.0, 0.3);
    let held = Point3::new(0.45, 0.0, 0.25);
    let target = Point3::new(0.6, 0.1, 0.1);
    let steps = RuleTask::parse("Hammer the nail.")
        .expect("format")
        .poses(&hand, &held, &target);
    assert_eq!(steps.len(), 2);
    // the held point lands 5 cm above the target, then 6 cm lower
    let moved = steps[0].world_from_hand * hand.inverse() * held;
    assert!((moved - Point3::new(0.6, 0.1, 0.15)).norm() < 1e-12);
    assert!(
        (steps[1].world_from_hand.translation.z - steps[0].world_from_hand.translation.z + 0.06)
            .abs()
            < 1e-12
    );
    let steps = RuleTask::parse("Put the spoon into the cup.")
        .expect("format")
        .poses(&hand, &held, &target);
    assert_eq!(steps.last().map(|s| s.gripper), Some(Gripper::Open));
    let steps = RuleTask::parse("Open the drawer.")
        .expect("format")
        .poses(&hand, &held, &target);
    assert_eq!(steps.len(), 1);
    assert!(
        (steps[0].world_from_hand.translation.z - 0.2).abs() < 1e-12,
        "backward: against the approach axis (+z here)"
    );
}

/// Walks a JSON Schema: every object forbids extra properties and requires all of its own.
fn check_strict(v: &serde_json::Value, path: &str, objects: &mut usize) {
    match v {
        serde_json::Value::Object(m) => {
            if m.get("type").and_then(|t| t.as_str()) == Some("object") {
                *objects += 1;
                assert_eq!(
                    m.get("additionalProperties"),
                    Some(&serde_json::Value::Bool(false)),
                    "{path}"
                );
                let props: Vec<&String> = m["properties"]
                    .as_object()
                    .expect("properties")
                    .keys()
                    .collect();
                let mut req: Vec<&str> = m["required"]
                    .as_array()
                    .expect("required")
                    .iter()
                    .map(|x| x.as_str().expect("name"))
                    .collect();
                let mut props: Vec<&str> = props.iter().map(|s| s.as_str()).collect();
                req.sort_unstable();
                props.sort_unstable();
                assert_eq!(req, props, "{path}: every property required");
            }
            for (k, x) in m {
                check_strict(x, &format!("{path}/{k}"), objects);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                check_strict(x, &format!("{path}/{i}"), objects);
            }
        }
        _ => {}
    }
}

/// Makes an instance of a schema node (first enum value, ids "1", numbers 1).
fn instance(v: &serde_json::Value) -> serde_json::Value {
    use serde_json::{Value, json};
    if let Some(e) = v.get("enum") {
        return e[0].clone();
    }
    match v.get("type").and_then(|t| t.as_str()) {
        Some("object") => {
            let mut m = serde_json::Map::new();
            for (k, p) in v["properties"].as_object().expect("properties") {
                m.insert(k.clone(), instance(p));
            }
            Value::Object(m)
        }
        Some("array") => {
            let n = v.get("minItems").and_then(Value::as_u64).unwrap_or(1) as usize;
            Value::Array((0..n).map(|_| instance(&v["items"])).collect())
        }
        Some("string") => json!("1"),
        Some("number") => json!(1.0),
        _ => Value::Null,
    }
}

#[test]
fn schema_is_strict_and_describes_exactly_what_parse_json_reads() {
    let s = schema();
    let mut objects = 0;
    check_strict(&s, "", &mut objects);
    assert!(objects > 15);
    let shipped: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("schema/constraints.schema.json"),
        )
        .expect("schema file"),
    )
    .expect("JSON");
    assert_eq!(shipped, s);
    let kinds = s["properties"]["constraints"]["items"]["anyOf"]
        .as_array()
        .expect("anyOf");
    let actions = s["properties"]["subsequent_actions"]["items"]["anyOf"]
        .as_array()
        .expect("anyOf");
    assert_eq!(kinds.len(), 15);
    for k in kinds {
        let doc = serde_json::json!({"constraints": [instance(k)], "subsequent_actions": actions.iter().map(instance).collect::<Vec<_>>()});
        let set: ConstraintSet =
            parse_json(&doc.to_string()).unwrap_or_else(|e| panic!("{doc}: {e}"));
        assert_eq!(set.constraints.len(), 1);
        assert_eq!(set.actions.len(), actions.len());
    }
    // what the schema forbids, the parser refuses
    let extra = r#"{"constraints": [{"type": "keep_orientation", "weight": 1, "why": "x"}], "subsequent_actions": []}"#;
    assert!(matches!(parse_json(extra), Err(Error::Json { .. })));
    let missing = r#"{"constraints": [{"type": "above_table", "a": "1", "weight": 1}], "subsequent_actions": []}"#;
    assert!(matches!(parse_json(missing), Err(Error::Json { .. })));
    assert!(matches!(
        parse_json(r#"{"constraints": [], "subsequent_actions": []}"#),
        Err(Error::EmptyBlock { .. })
    ));
}

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/constraints")
}

#[test]
fn every_shipped_task_example_solves() {
    let solver = Solver::new(LmSettings::default()).expect("settings");
    let mut tasks = 0;
    let mut names: Vec<PathBuf> = std::fs::read_dir(fixtures())
        .expect("fixtures folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".elements.json"))
        .collect();
    names.sort();
    for el_path in names {
        let stem = el_path
            .to_string_lossy()
            .trim_end_matches(".elements.json")
            .to_string();
        let el = Elements::from_json(&std::fs::read_to_string(&el_path).expect("read"))
            .expect("elements");
        for (ext, parse) in [
            (
                ".constraints.txt",
                parse_text as fn(&str) -> Result<ConstraintSet, Error>,
            ),
            (".constraints.json", parse_json),
        ] {
            let path = PathBuf::from(format!("{stem}{ext}"));
            let Ok(text) = std::fs::read_to_string(&path) else {
                continue;
            };
            let set = parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let p = Problem::new(&set, &el).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let r = if p.has_inequalities() {
                solver.solve_bounded(&p)
            } else {
                solver.solve(&p)
            };
            assert!(r.converged(), "{}: {r:?}", path.display());
            tasks += 1;
        }
    }
    assert!(tasks >= 5, "{tasks} examples");
}

#[test]
fn terms_serialise_for_other_solvers() {
    let p = single("Point 2 is 8 cm above the table surface.", &scene());
    let v = serde_json::to_value(&p.terms).expect("JSON");
    assert_eq!(v[0]["term"]["type"], "plane_offset");
    assert!(matches!(p.terms[0].term, Term::PlaneOffset { .. }));
}
