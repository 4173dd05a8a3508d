//! Planner tests: scenes and requests, the checker, RRT-Connect outcomes, simplification,
//! time parameterisation, and MotionBenchMaker problems from the developers' shared data.

use std::path::PathBuf;
use std::time::Duration;

use copa_plan::{
    AttachedObject, Checker, ContactKind, MotionCheck, PlanError, PlanStatus, PlannerSettings,
    Request, RobotCollision, Sampler, Scene, ShapeSpec, VALIDATION_RESOLUTION, Validity, World,
    parry3d, path_length, plan, rrt_connect, simplify, time_parameterize, validate_path,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};

const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn panda() -> RobotCollision {
    RobotCollision::panda().expect("the shipped Panda loads")
}

/// A configuration drawn uniformly within the joint limits of the checker's robot.
fn random_config(checker: &Checker, rng: &mut impl Rng) -> Vec<f64> {
    let chain = checker.robot().chain();
    chain.random_configuration(rng)
}

/// A wall in front of the robot between two configurations on either side of it.
fn wall_problem() -> (Checker, Vec<f64>, Vec<f64>) {
    let mut world = World::new();
    world
        .add_box(
            "wall",
            &Isometry3::translation(0.45, 0.0, 0.4),
            Vector3::new(0.02, 0.12, 0.4),
        )
        .expect("box");
    world
        .add_box(
            "table",
            &Isometry3::translation(0.5, 0.0, -0.06),
            Vector3::new(0.6, 0.8, 0.05),
        )
        .expect("box");
    let checker = Checker::new(world, panda());
    let start = vec![-0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
    let goal = vec![0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
    (checker, start, goal)
}

#[test]
fn shipped_panda_has_geometry_and_self_pairs() {
    let robot = panda();
    assert_eq!(robot.dof(), 7);
    let links = robot.geometry_links();
    for l in [
        "panda_link0",
        "panda_link7",
        "panda_hand",
        "panda_leftfinger",
    ] {
        assert!(links.contains(&l), "{l} missing from {links:?}");
    }
    let checker = Checker::new(World::new(), robot);
    assert!(!checker.self_pairs().is_empty());
    assert!(checker.is_valid(&READY));
    assert_eq!(checker.check(&READY), Validity::Valid);
    // Some seeded random configurations fold the arm onto itself; they are named as such.
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
    let found = (0..2000).find_map(|_| {
        let q = random_config(&checker, &mut rng);
        match checker.check(&q) {
            Validity::Collision { contacts } => Some((q, contacts)),
            _ => None,
        }
    });
    let (q, contacts) = found.expect("no self-collision in 2000 samples");
    assert!(!checker.is_valid(&q));
    assert!(
        contacts
            .iter()
            .all(|c| c.kind == ContactKind::SelfCollision)
    );
    assert!(!checker.check_exact(&q).is_valid());
}

#[test]
fn wall_problem_is_not_solved_by_a_straight_motion() {
    let (checker, start, goal) = wall_problem();
    assert!(checker.is_valid(&start) && checker.is_valid(&goal));
    assert!(!checker.motion_valid(&start, &goal));
}

#[test]
fn same_seed_same_path_with_and_without_threads() {
    let (checker, start, goal) = wall_problem();
    for sampler in [Sampler::Random, Sampler::Halton] {
        let settings = PlannerSettings {
            seed: 7,
            sampler,
            max_time: Duration::from_secs(30),
            ..PlannerSettings::default()
        };
        let a =
            rrt_connect(&checker, &start, std::slice::from_ref(&goal), &settings).expect("plan");
        let b =
            rrt_connect(&checker, &start, std::slice::from_ref(&goal), &settings).expect("plan");
        let c = rrt_connect(
            &checker,
            &start,
            std::slice::from_ref(&goal),
            &PlannerSettings {
                threads: 3,
                ..settings.clone()
            },
        )
        .expect("plan");
        assert!(a.solved(), "{sampler:?}: {}", a.status);
        assert!(a.iterations > 0);
        assert_eq!(a.path, b.path);
        assert_eq!(a.path, c.path, "threads changed the path");
        assert_eq!(c.search, 0);
        let other = rrt_connect(
            &checker,
            &start,
            std::slice::from_ref(&goal),
            &PlannerSettings {
                seed: 8,
                ..settings.clone()
            },
        )
        .expect("plan");
        assert!(other.solved());
        assert_ne!(a.path, other.path, "the seed has no effect");
    }
}

#[test]
fn returned_paths_and_trajectories_are_valid() {
    let (checker, start, goal) = wall_problem();
    let settings = PlannerSettings {
        seed: 3,
        max_time: Duration::from_secs(30),
        ..PlannerSettings::default()
    };
    let result = plan(&checker, &start, std::slice::from_ref(&goal), &settings).expect("plan");
    assert!(result.report.solved());
    let raw = &result.report.path;
    assert_eq!(raw.first(), Some(&start));
    assert_eq!(raw.last(), Some(&goal));
    validate_path(&checker, raw, VALIDATION_RESOLUTION).expect("raw path valid");
    let simplified = &result.path;
    validate_path(&checker, simplified, VALIDATION_RESOLUTION).expect("simplified path valid");
    assert_eq!(simplified.first(), Some(&start));
    assert_eq!(simplified.last(), Some(&goal));
    let s = result.simplify.as_ref().expect("report");
    assert!(s.length_after <= s.length_before + 1e-9);
    assert!((path_length(simplified) - s.length_after).abs() < 1e-9);
    let t = result.trajectory.as_ref().expect("trajectory");
    assert!(t.times.windows(2).all(|w| w[1] > w[0]));
    assert_eq!(t.positions.first(), Some(&start));
    assert_eq!(t.positions.last(), Some(&goal));
    let vel = checker.robot().velocity_limits();
    let acc = checker.robot().acceleration_limits();
    for (v, a) in t.velocities.iter().zip(&t.accelerations) {
        for j in 0..7 {
            assert!(v[j].abs() <= vel[j] * (1.0 + 1e-9));
            assert!(a[j].abs() <= acc[j] * (1.0 + 1e-9));
        }
    }
    // Sampled at 100 Hz (plus the waypoint instants): gaps never exceed 10 ms.
    assert!(t.times.windows(2).all(|w| w[1] - w[0] <= 0.01 + 1e-9));
    // Every sample lies on the validated path.
    for q in &t.positions {
        assert!(checker.is_valid(q));
    }
}

#[test]
fn start_in_collision_names_link_and_object() {
    let robot = panda();
    let hand = robot
        .frame_pose("panda_hand", &READY)
        .expect("hand pose")
        .translation
        .vector;
    let mut world = World::new();
    world
        .add_sphere("ball", Point3::from(hand), 0.03)
        .expect("sphere");
    let checker = Checker::new(world, robot);
    let report = rrt_connect(
        &checker,
        &READY,
        &[vec![0.5, -0.5, 0.0, -2.0, 0.0, 1.6, 0.785]],
        &PlannerSettings::default(),
    )
    .expect("plan");
    let PlanStatus::StartInCollision { contacts } = &report.status else {
        panic!("unexpected {}", report.status);
    };
    assert!(
        contacts
            .iter()
            .any(|c| c.first == "panda_hand" && c.second == "ball" && c.kind == ContactKind::World),
        "{contacts:?}"
    );
    assert!(report.path.is_empty());
}

#[test]
fn goal_outcomes_and_timeout() {
    let (checker, start, goal) = wall_problem();
    // Goal in collision: the arm reaching into the wall.
    let low = vec![0.0, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
    assert!(!checker.is_valid(&low));
    let r = rrt_connect(
        &checker,
        &start,
        std::slice::from_ref(&low),
        &PlannerSettings::default(),
    )
    .expect("plan");
    let PlanStatus::GoalInCollision { goal: 0, contacts } = &r.status else {
        panic!("unexpected {}", r.status);
    };
    assert!(
        contacts
            .iter()
            .any(|c| c.second == "wall" && c.kind == ContactKind::World),
        "{contacts:?}"
    );
    // Goal outside limits, named.
    let mut out = goal.clone();
    out[3] = 0.2;
    let r = rrt_connect(
        &checker,
        &start,
        &[out.clone()],
        &PlannerSettings::default(),
    )
    .expect("plan");
    match &r.status {
        PlanStatus::GoalOutsideLimits {
            goal: 0,
            joint,
            value,
            ..
        } => {
            assert_eq!(joint, "panda_joint4");
            assert_eq!(*value, 0.2);
        }
        other => panic!("unexpected {other}"),
    }
    // How far beyond the limit (-0.0698): the tolerance that would move it onto the limit.
    let beyond = r.status.goal_beyond_limit().expect("a distance");
    assert!((beyond - 0.2698).abs() < 1e-12, "{beyond}");
    assert!(
        r.status.to_string().ends_with("0.2698 beyond"),
        "{}",
        r.status
    );
    assert_eq!(PlanStatus::Solved.goal_beyond_limit(), None);
    // Within the tolerance it is moved onto the limit and planned.
    let mut near = goal.clone();
    near[3] = -0.0698 + 0.001;
    let settings = PlannerSettings {
        goal_limit_tolerance: 0.002,
        max_time: Duration::from_secs(30),
        ..PlannerSettings::default()
    };
    let r = rrt_connect(&checker, &start, &[near], &settings).expect("plan");
    assert!(r.solved(), "{}", r.status);
    assert_eq!(r.path.last().map(|q| q[3]), Some(-0.0698));
    // A tolerance written to a few decimals covers the distance printed to them; a distance
    // beyond it by more than a rounding is refused.
    let settings = PlannerSettings {
        goal_limit_tolerance: 0.0006,
        ..settings
    };
    let mut just = goal.clone();
    just[3] = -0.0698 + 0.0006 + 1e-12;
    let r = rrt_connect(&checker, &start, &[just.clone()], &settings).expect("plan");
    assert!(r.solved(), "{}", r.status);
    just[3] += 1e-6;
    let r = rrt_connect(&checker, &start, &[just], &settings).expect("plan");
    assert!(r.status.goal_beyond_limit().is_some(), "{}", r.status);
    // A bad goal among good ones is skipped; the path reaches the good one.
    let r = rrt_connect(
        &checker,
        &start,
        &[low, goal.clone()],
        &PlannerSettings {
            max_time: Duration::from_secs(30),
            ..PlannerSettings::default()
        },
    )
    .expect("plan");
    assert!(r.solved());
    assert_eq!(r.goal_index, Some(1));
    // Timeout and iteration limit, with statistics.
    let r = rrt_connect(
        &checker,
        &start,
        std::slice::from_ref(&goal),
        &PlannerSettings {
            max_time: Duration::ZERO,
            ..PlannerSettings::default()
        },
    )
    .expect("plan");
    assert!(
        matches!(r.status, PlanStatus::Timeout { nodes: 2, .. }),
        "{}",
        r.status
    );
    let r = rrt_connect(
        &checker,
        &start,
        std::slice::from_ref(&goal),
        &PlannerSettings {
            max_iterations: 1,
            ..PlannerSettings::default()
        },
    )
    .expect("plan");
    match r.status {
        PlanStatus::IterationLimit { iterations, nodes } => {
            assert_eq!(iterations, 1);
            assert!(nodes >= 2);
        }
        PlanStatus::Solved => {}
        other => panic!("unexpected {other}"),
    }
    // Wrong lengths and settings are errors.
    assert!(matches!(
        rrt_connect(
            &checker,
            &start[..6],
            std::slice::from_ref(&goal),
            &PlannerSettings::default()
        ),
        Err(PlanError::WrongDof {
            expected: 7,
            got: 6
        })
    ));
    assert!(matches!(
        rrt_connect(
            &checker,
            &start,
            &[goal],
            &PlannerSettings {
                range: -1.0,
                ..PlannerSettings::default()
            }
        ),
        Err(PlanError::BadSetting { name: "range", .. })
    ));
}

#[test]
fn attached_objects_are_checked() {
    let robot = panda();
    let mut world = World::new();
    world
        .add_box(
            "table",
            &Isometry3::translation(0.5, 0.0, 0.0),
            Vector3::new(0.3, 0.5, 0.1),
        )
        .expect("box");
    let mut checker = Checker::new(world, robot);
    assert!(checker.is_valid(&READY));
    // A long rod held by the hand pokes down into the table.
    let rod = AttachedObject {
        id: "rod".into(),
        link: "panda_hand".into(),
        shapes: vec![(
            Isometry3::translation(0.0, 0.0, 0.3),
            ShapeSpec::Cylinder {
                radius: 0.01,
                half_height: 0.25,
            },
        )],
        touch_links: vec!["panda_leftfinger".into(), "panda_rightfinger".into()],
    };
    checker.attach(&rod).expect("attach");
    assert!(!checker.is_valid(&READY));
    let Validity::Collision { contacts } = checker.check(&READY) else {
        panic!("not in collision");
    };
    assert!(
        contacts.iter().any(|c| c.first == "rod"
            && c.second == "table"
            && c.kind == ContactKind::AttachedWorld)
    );
    // Allowing the pair makes it free again.
    checker.allow("rod", "table");
    assert!(checker.is_valid(&READY), "{}", checker.check(&READY));
    // A block between the fingers may touch them, but not the links it is not allowed to.
    assert!(checker.detach("rod"));
    let block = AttachedObject {
        id: "block".into(),
        link: "panda_hand".into(),
        shapes: vec![(
            Isometry3::translation(0.0, 0.0, 0.1),
            ShapeSpec::Box {
                half_extents: Vector3::new(0.045, 0.045, 0.02),
            },
        )],
        touch_links: vec!["panda_leftfinger".into(), "panda_rightfinger".into()],
    };
    checker.attach(&block).expect("attach");
    assert!(checker.is_valid(&READY), "{}", checker.check(&READY));
    let untouchable = AttachedObject {
        touch_links: Vec::new(),
        ..block
    };
    checker.attach(&untouchable).expect("attach");
    let Validity::Collision { contacts } = checker.check(&READY) else {
        panic!("the fingers' contact was missed");
    };
    assert!(
        contacts
            .iter()
            .all(|c| c.kind == ContactKind::AttachedRobot)
    );
    assert!(contacts.iter().any(|c| c.second.ends_with("finger")));
    assert!(!checker.is_valid(&READY));
    // Unknown links are errors.
    let bad = AttachedObject {
        link: "no_such_link".into(),
        ..rod
    };
    assert!(matches!(
        checker.attach(&bad),
        Err(PlanError::Unknown { .. })
    ));
}

/// A world with every kind of shape near the arm.
fn mixed_world() -> World {
    let mut w = World::new();
    let rot = Isometry3::new(Vector3::new(0.5, 0.2, 0.4), Vector3::new(0.3, -0.2, 0.7));
    w.add_box("box", &rot, Vector3::new(0.08, 0.1, 0.05))
        .expect("box");
    w.add_sphere("sphere", Point3::new(0.3, -0.4, 0.5), 0.1)
        .expect("sphere");
    w.add_cylinder(
        "cylinder",
        &Isometry3::new(Vector3::new(-0.3, 0.4, 0.4), Vector3::new(0.5, 0.0, 0.0)),
        0.06,
        0.2,
    )
    .expect("cylinder");
    w.add_capsule(
        "capsule",
        &Isometry3::new(Vector3::new(0.0, -0.5, 0.8), Vector3::new(0.0, 1.2, 0.0)),
        0.05,
        0.2,
    )
    .expect("capsule");
    // A tetrahedron mesh.
    let v = vec![
        Point3::new(-0.4, -0.3, 0.2),
        Point3::new(-0.2, -0.3, 0.2),
        Point3::new(-0.3, -0.1, 0.2),
        Point3::new(-0.3, -0.2, 0.5),
    ];
    let t = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]];
    w.add_trimesh("mesh", &Isometry3::identity(), v, t)
        .expect("mesh");
    let cloud: Vec<Point3<f64>> = (0..400)
        .map(|i| {
            let a = i as f64 * 0.05;
            Point3::new(
                0.6 + 0.1 * a.cos(),
                -0.1 + 0.1 * a.sin(),
                0.1 + 0.001 * i as f64,
            )
        })
        .collect();
    let voxels = w.add_point_cloud("cloud", &cloud, 0.02).expect("cloud");
    assert!(voxels > 10 && voxels <= 400);
    w
}

#[test]
fn fast_check_never_says_free_when_the_exact_check_collides() {
    let checker = Checker::new(mixed_world(), panda());
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    let (mut exact_hits, mut agree) = (0, 0);
    let n = 300;
    for _ in 0..n {
        let q = random_config(&checker, &mut rng);
        let fast = checker.is_valid(&q);
        let exact = checker.check_exact(&q);
        if !exact.is_valid() {
            exact_hits += 1;
            assert!(!fast, "fast check says free at {q:?}, exact: {exact}");
        }
        // The detailed check gives the fast answer.
        assert_eq!(checker.check(&q).is_valid(), fast, "at {q:?}");
        if fast == exact.is_valid() {
            agree += 1;
        }
    }
    // The property is not vacuous, and the padding rarely changes the answer.
    assert!(exact_hits > n / 10, "only {exact_hits} colliding samples");
    assert!(
        agree >= n * 95 / 100,
        "fast and exact agree on only {agree} of {n}"
    );
}

#[test]
fn held_cells_are_checked_as_exactly_as_parry_checks_them() {
    // A held object made of tilted 2 cm cells, as copa attaches a grasped part.
    let cells: Vec<(Isometry3<f64>, ShapeSpec)> = (0..12)
        .map(|i| {
            let x = f64::from(i % 3) * 0.02 - 0.02;
            let y = f64::from(i / 3) * 0.02 - 0.03;
            (
                Isometry3::new(Vector3::new(x, y, 0.14), Vector3::new(0.3, -0.2, 0.1)),
                ShapeSpec::Box {
                    half_extents: Vector3::new(0.012, 0.011, 0.015),
                },
            )
        })
        .collect();
    // Every kind of shape, and a voxelised shelf where the hand often is.
    let mut world = mixed_world();
    let sheet: Vec<Point3<f64>> = (0..1200)
        .map(|i| {
            let (u, v) = (f64::from(i % 40), f64::from(i / 40));
            Point3::new(
                0.1 + 0.015 * u,
                -0.3 + 0.02 * v,
                0.35 + 0.01 * (u * 0.3).sin(),
            )
        })
        .collect();
    world.add_point_cloud("shelf", &sheet, 0.02).expect("cloud");
    let mut checker = Checker::new(world, panda());
    checker
        .attach(&AttachedObject {
            id: "held".into(),
            link: "panda_hand".into(),
            shapes: cells,
            touch_links: vec!["panda_leftfinger".into(), "panda_rightfinger".into()],
        })
        .expect("attach");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(23);
    let held = |v: &Validity| match v {
        Validity::Collision { contacts } => contacts
            .iter()
            .filter(|c| c.first == "held")
            .map(|c| c.second.clone())
            .collect::<Vec<_>>(),
        _ => Vec::new(),
    };
    let (mut touching, mut same) = (0, 0);
    let n = 600;
    for _ in 0..n {
        let q = random_config(&checker, &mut rng);
        let exact = held(&checker.check_exact(&q));
        let fast = held(&checker.check(&q));
        if !exact.is_empty() {
            touching += 1;
            assert!(
                exact.iter().all(|o| fast.contains(o)),
                "at {q:?} parry finds {exact:?}, the closed-form test {fast:?}"
            );
            assert!(!checker.is_valid(&q));
        }
        if exact == fast {
            same += 1;
        }
    }
    assert!(
        touching > n / 20,
        "only {touching} contacts of the held cells"
    );
    assert!(
        same >= n * 98 / 100,
        "the same contacts at only {same} of {n}"
    );
}

#[test]
fn world_queries_name_objects() {
    let w = mixed_world();
    assert_eq!(
        w.object_ids(),
        ["box", "sphere", "cylinder", "capsule", "mesh", "cloud"]
    );
    let cube = parry3d::shape::Cuboid::new(Vector3::new(0.01f32, 0.01, 0.01));
    assert_eq!(
        w.intersects_shape(&cube, &Isometry3::translation(0.3, -0.4, 0.5)),
        Some("sphere")
    );
    assert_eq!(
        w.intersects_shape(&cube, &Isometry3::translation(0.0, 0.0, 3.0)),
        None
    );
    assert_eq!(
        w.sphere_collides(&Point3::new(-0.3, 0.4, 0.4), 0.01),
        Some("cylinder")
    );
    // The cylinder's axis is its local z: after turning 0.5 rad about x, its top is not on z.
    assert_eq!(
        w.sphere_collides(&Point3::new(-0.3, 0.4, 0.62), 0.005),
        None
    );
    let (d, id) = w
        .distance_to_shape(&cube, &Isometry3::translation(0.3, -0.4, 0.65))
        .expect("distance");
    assert_eq!(id, "sphere");
    assert!((d - 0.04).abs() < 1e-3, "{d}");
    assert!(matches!(
        World::new().add_sphere("bad", Point3::origin(), -1.0),
        Err(PlanError::BadShape { .. })
    ));
}

#[test]
fn motion_checks_find_thin_obstacles_between_samples_of_a_coarse_resolution() {
    let (checker, start, goal) = wall_problem();
    assert!(!checker.motion_valid_at(&start, &goal, 32.0));
    // One sample in the middle of a long motion is not enough to see the wall everywhere,
    // but the default resolution is.
    let mut fine = checker.clone();
    fine.set_resolution(64.0).expect("resolution");
    assert!(!fine.motion_valid(&start, &goal));
    assert!(fine.set_resolution(0.0).is_err());
}

#[test]
fn swept_motions_are_free_between_their_samples() {
    let checker = Checker::new(mixed_world(), panda());
    assert!(checker.motion_is_proven());
    let mut sampled = checker.clone();
    sampled.set_motion_check(MotionCheck::Sampled);
    assert!(!sampled.motion_is_proven());
    let chain = checker.robot().chain().clone();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(21);
    let (mut proven, mut tried, mut sampled_only) = (0, 0, 0);
    while tried < 150 {
        let a = random_config(&checker, &mut rng);
        if !checker.is_valid(&a) {
            continue;
        }
        let b: Vec<f64> = a
            .iter()
            .enumerate()
            .map(|(i, x)| {
                (x + 0.8 * (rng.random::<f64>() - 0.5)).clamp(chain.lower()[i], chain.upper()[i])
            })
            .collect();
        if !checker.is_valid(&b) {
            continue;
        }
        tried += 1;
        let path = vec![a.clone(), b.clone()];
        // A coarse resolution is enough for a proof.
        if checker.motion_valid_at(&a, &b, 4.0) {
            proven += 1;
            validate_path(&checker, &path, 512.0).expect("a proven motion is free at 1/512 rad");
            assert!(checker.motion_valid_at(&a, &b, 32.0));
        }
        if sampled.motion_valid_at(&a, &b, 4.0) && validate_path(&checker, &path, 512.0).is_err() {
            sampled_only += 1;
            assert!(!checker.motion_valid_at(&a, &b, 4.0));
        }
    }
    assert!(proven > 30, "only {proven} of {tried} motions proven free");
    // Sampling at 4 per radian lets some contacts through; the swept test never does.
    assert!(
        sampled_only > 0,
        "no motion slipped through the sampled test"
    );
}

#[test]
fn plans_with_sampled_motions_are_still_validated() {
    let (mut checker, start, goal) = wall_problem();
    checker.set_motion_check(MotionCheck::Sampled);
    let result = plan(
        &checker,
        &start,
        std::slice::from_ref(&goal),
        &PlannerSettings::default(),
    )
    .expect("plan");
    assert!(result.report.solved());
    validate_path(&checker, &result.path, VALIDATION_RESOLUTION).expect("valid path");
}

#[test]
fn time_parameterisation_follows_the_limits() {
    let names: Vec<String> = (1..=2).map(|i| format!("j{i}")).collect();
    let path = vec![vec![0.0, 0.0], vec![2.0, 0.0], vec![2.0, 0.01]];
    let t = time_parameterize(&path, &names, &[1.0, 1.0], &[2.0, 2.0], 50.0).expect("timed");
    // Segment 1: accelerate 0.5 s to 1 rad/s, cruise 1.5 s, brake 0.5 s = 2.5 s.
    // Segment 2: 0.01 rad, triangle: 2 * sqrt(0.01 / 2) s.
    let expect = 2.5 + 2.0 * (0.01f64 / 2.0).sqrt();
    assert!((t.duration() - expect).abs() < 1e-9, "{}", t.duration());
    assert_eq!(t.positions.last(), Some(&vec![2.0, 0.01]));
    let peak = t.velocities.iter().map(|v| v[0].abs()).fold(0.0, f64::max);
    assert!((peak - 1.0).abs() < 1e-9);
    assert!(time_parameterize(&path, &names, &[1.0, 0.0], &[2.0, 2.0], 50.0).is_err());
    assert!(time_parameterize(&path, &names, &[1.0, 1.0], &[2.0, 2.0], 0.0).is_err());
}

const SCENE: &str = r#"
name: demo
world:
  collision_objects:
    - id: shelf
      pose: {position: {x: 0.1, y: 0, z: 0}, orientation: {x: 0, y: 0, z: 0, w: 1}}
      primitives:
        - type: box
          dimensions: [0.2, 0.4, 0.02]
        - type: 3
          dimensions: [0.3, 0.05]
      primitive_poses:
        - position: [0.5, 0, 0.3]
          orientation: [0, 0, 0, 1]
        - position: [0.5, 0.3, 0.3]
          orientation: [0, 0, 0, 2]
    - id: tri
      meshes:
        - vertices: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]]
          triangles: [{vertex_indices: [0, 1, 2]}]
      mesh_poses:
        - position: [1, 1, 1]
allowed_collision_matrix:
  entry_names: [panda_hand, shelf]
  entry_values:
    - [false, true]
    - [true, false]
robot_state:
  joint_state:
    name: [panda_finger_joint1]
    position: [0.02]
  attached_collision_objects:
    - link_name: panda_hand
      touch_links: [panda_leftfinger]
      object:
        id: cup
        primitives: [{type: sphere, dimensions: [0.03]}]
        primitive_poses: [{position: [0, 0, 0.1]}]
"#;

const REQUEST: &str = r#"
group_name: panda_arm
allowed_planning_time: 5
start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.035]
goal_constraints:
  - joint_constraints:
      - {joint_name: panda_joint1, position: 0.5}
      - {joint_name: panda_joint2, position: -0.5}
      - {joint_name: panda_joint3, position: 0}
      - {joint_name: panda_joint4, position: -2}
      - {joint_name: panda_joint5, position: 0}
      - {joint_name: panda_joint6, position: 1.6}
      - {joint_name: panda_joint7, position: 0.785}
"#;

#[test]
fn scenes_and_requests_parse() {
    let scene = Scene::from_yaml_str(SCENE, "demo.yaml").expect("scene");
    assert_eq!(scene.name, "demo");
    assert_eq!(scene.objects.len(), 2);
    let shelf = &scene.objects[0];
    assert_eq!(shelf.shapes.len(), 2);
    let (pose, shape) = &shelf.shapes[0];
    assert!((pose.translation.vector - Vector3::new(0.6, 0.0, 0.3)).norm() < 1e-12);
    assert_eq!(
        *shape,
        ShapeSpec::Box {
            half_extents: Vector3::new(0.1, 0.2, 0.01)
        }
    );
    assert_eq!(
        shelf.shapes[1].1,
        ShapeSpec::Cylinder {
            radius: 0.05,
            half_height: 0.15
        }
    );
    assert!(matches!(
        scene.objects[1].shapes[0].1,
        ShapeSpec::TriMesh { .. }
    ));
    assert_eq!(scene.allowed, vec![("panda_hand".into(), "shelf".into())]);
    assert_eq!(scene.attached.len(), 1);
    assert_eq!(scene.attached[0].id, "cup");
    assert_eq!(
        scene.attached[0].touch_links,
        vec!["panda_leftfinger".to_string()]
    );
    let checker = Checker::from_scene(&scene, panda()).expect("checker");
    assert!(checker.allowed().is_allowed("shelf", "panda_hand"));
    assert_eq!(checker.world().object_ids(), ["shelf", "tri"]);

    let request = Request::from_yaml_str(REQUEST, "req.yaml").expect("request");
    let chain = panda().chain().clone();
    assert_eq!(request.start_arm(&chain).expect("start"), READY.to_vec());
    assert_eq!(request.goal_configs(&chain).expect("goals").len(), 1);
    assert_eq!(request.start_value("panda_finger_joint1"), Some(0.035));
    assert_eq!(request.allowed_planning_time, Some(5.0));
}

#[test]
fn finger_values_are_clamped_unless_kept_as_given() {
    let clamped = panda()
        .with_joint_value("panda_finger_joint1", 0.065)
        .expect("finger");
    let given = panda()
        .with_joint_value_unclamped("panda_finger_joint1", 0.065)
        .expect("finger");
    assert_eq!(clamped.joint_value("panda_finger_joint1"), Some(0.04));
    assert_eq!(given.joint_value("panda_finger_joint1"), Some(0.065));
    assert_eq!(given.joint_value("panda_joint1"), None, "a chain joint");
    assert_eq!(given.joint_value("no_such_joint"), None);
    // The finger's spheres follow the value: 2.5 cm further out, as one rigid set.
    for finger in ["panda_leftfinger", "panda_rightfinger"] {
        let a = clamped.world_spheres(finger, &READY).expect("spheres");
        let b = given.world_spheres(finger, &READY).expect("spheres");
        assert!(!a.is_empty() && a.len() == b.len());
        for ((ca, ra), (cb, rb)) in a.iter().zip(&b) {
            assert!(
                ((ca - cb).norm() - 0.025).abs() < 1e-9,
                "{finger}: moved {}",
                (ca - cb).norm()
            );
            assert_eq!(ra, rb);
        }
    }
}

#[test]
fn bad_yaml_names_file_line_and_field() {
    let e =
        Scene::from_yaml_str("world:\n  collision_objects: [\n", "s.yaml").expect_err("must fail");
    match e {
        PlanError::Yaml {
            source_name, line, ..
        } => {
            assert_eq!(source_name, "s.yaml");
            assert!(line >= 2, "line {line}");
        }
        other => panic!("unexpected {other}"),
    }
    let bad_type = SCENE.replace("type: box", "type: torus");
    let e = Scene::from_yaml_str(&bad_type, "s.yaml").expect_err("must fail");
    let text = e.to_string();
    assert!(
        text.contains("world.collision_objects[0].primitives[0]") && text.contains("torus"),
        "{text}"
    );
    let negative = SCENE.replace("[0.3, 0.05]", "[0.3, -0.05]");
    assert!(matches!(
        Scene::from_yaml_str(&negative, "s.yaml"),
        Err(PlanError::BadField { .. })
    ));
    let missing = REQUEST.replace("- {joint_name: panda_joint4, position: -2}", "");
    let request = Request::from_yaml_str(&missing, "r.yaml").expect("parses");
    let e = request
        .goal_configs(panda().chain())
        .expect_err("must fail");
    assert!(e.to_string().contains("panda_joint4"), "{e}");
    assert!(e.to_string().contains("r.yaml"), "{e}");
    assert!(Request::from_yaml_str("", "r.yaml").is_err());
    assert!(matches!(
        copa_plan::load_scene("no/such/scene.yaml"),
        Err(PlanError::Io { .. })
    ));
}

/// The shared data folder: `COPA_SHARED_DIR` or `<workspace>/../shared`.
fn shared_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("COPA_SHARED_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
        PathBuf::from,
    );
    dir.is_dir().then_some(dir)
}

/// Unpacks the MotionBenchMaker problems under the workspace's target folder.
fn mbm_problems() -> Result<PathBuf, String> {
    let shared = shared_dir().ok_or("no shared data folder")?;
    let tarball = shared.join("data/motion-bench-maker/panda-problems.tar.bz2");
    if !tarball.is_file() {
        return Err(format!("{} is missing", tarball.display()));
    }
    let out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/copa-plan-mbm");
    let problems = out.join("problems");
    if !problems.join("box_panda/scene0100.yaml").is_file() {
        std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
        let status = std::process::Command::new("tar")
            .arg("xjf")
            .arg(&tarball)
            .arg("-C")
            .arg(&out)
            .status()
            .map_err(|e| format!("tar: {e}"))?;
        if !status.success() {
            return Err(format!("tar failed: {status}"));
        }
    }
    Ok(problems)
}

/// Problem `i` of `family` (`bookshelf_small_panda`, ...): its checker, start and goals, with
/// the fingers where the request's start state puts them (MotionBenchMaker opens them to
/// 0.065 m, beyond their limit; MoveIt checks them so).
fn mbm_problem(
    problems: &std::path::Path,
    family: &str,
    i: usize,
) -> (Checker, Vec<f64>, Vec<Vec<f64>>) {
    let dir = problems.join(family);
    let scene = copa_plan::load_scene(dir.join(format!("scene{i:04}.yaml"))).expect("scene");
    let request =
        copa_plan::load_request(dir.join(format!("request{i:04}.yaml"))).expect("request");
    let mut robot = panda();
    if let Some(f) = request.start_value("panda_finger_joint1") {
        robot = robot
            .with_joint_value_unclamped("panda_finger_joint1", f)
            .expect("finger");
    }
    let start = request.start_arm(robot.chain()).expect("start");
    let goals = request.goal_configs(robot.chain()).expect("goals");
    let checker = Checker::from_scene(&scene, robot).expect("checker");
    (checker, start, goals)
}

#[test]
fn motion_bench_maker_problems_are_solved() {
    let problems = match mbm_problems() {
        Ok(p) => p,
        Err(reason) => {
            println!("SKIP motion_bench_maker_problems_are_solved: {reason}");
            return;
        }
    };
    let settings = PlannerSettings {
        max_time: Duration::from_secs(20),
        ..PlannerSettings::default()
    };
    for (family, i) in [
        ("bookshelf_small_panda", 1),
        ("box_panda", 1),
        ("cage_panda", 2),
        ("table_pick_panda", 1),
        ("table_under_pick_panda", 1),
    ] {
        let (checker, start, goals) = mbm_problem(&problems, family, i);
        let result = plan(&checker, &start, &goals, &settings).expect("plan");
        assert!(
            result.report.solved(),
            "{family} {i}: {}",
            result.report.status
        );
        validate_path(&checker, &result.report.path, VALIDATION_RESOLUTION).expect("valid");
        let (again, _) = simplify(&checker, &result.report.path, &settings);
        assert_eq!(again, result.path, "simplification is seeded");
    }
}

/// Problems whose seed-1 path at 32 samples per radian has a contact between its samples (found
/// by the 1/64 rad re-check): `plan` must still return a path that passes that check.
#[test]
fn plan_returns_paths_valid_at_the_validation_resolution() {
    let problems = match mbm_problems() {
        Ok(p) => p,
        Err(reason) => {
            println!("SKIP plan_returns_paths_valid_at_the_validation_resolution: {reason}");
            return;
        }
    };
    let settings = PlannerSettings {
        seed: 1,
        max_time: Duration::from_secs(20),
        ..PlannerSettings::default()
    };
    for (family, i) in [("table_pick_panda", 11), ("box_panda", 11)] {
        let dir = problems.join(family);
        let scene = copa_plan::load_scene(dir.join(format!("scene{i:04}.yaml"))).expect("scene");
        let request =
            copa_plan::load_request(dir.join(format!("request{i:04}.yaml"))).expect("request");
        let robot = panda();
        let start = request.start_arm(robot.chain()).expect("start");
        let goals = request.goal_configs(robot.chain()).expect("goals");
        let checker = Checker::from_scene(&scene, robot).expect("checker");
        let result = plan(&checker, &start, &goals, &settings).expect("plan");
        assert!(
            result.report.solved(),
            "{family} {i}: {}",
            result.report.status
        );
        validate_path(&checker, &result.path, VALIDATION_RESOLUTION).expect("valid at 1/64 rad");
        assert_eq!(result.path.first(), Some(&start));
    }
}

/// Balanced trees (the smaller one grows) against trees grown in turn, on the first problems
/// of the bookshelf and cage families: their goals sit between shelves or bars, where a goal
/// tree grows slowly. Grown in turn, the start tree fills the free space meanwhile (each of its
/// nodes a motion proven free, the costly kind); balanced, the goal tree gets the samples and
/// both trees stay small.
#[test]
fn balanced_trees_grow_fewer_nodes() {
    let problems = match mbm_problems() {
        Ok(p) => p,
        Err(reason) => {
            println!("SKIP balanced_trees_grow_fewer_nodes: {reason}");
            return;
        }
    };
    let mut total = [0usize; 2];
    for family in [
        "bookshelf_small_panda",
        "bookshelf_tall_panda",
        "cage_panda",
    ] {
        for i in 1..=6 {
            let (checker, start, goals) = mbm_problem(&problems, family, i);
            for (k, balanced) in [true, false].into_iter().enumerate() {
                let settings = PlannerSettings {
                    seed: 1,
                    balanced,
                    max_time: Duration::from_secs(20),
                    ..PlannerSettings::default()
                };
                let report = rrt_connect(&checker, &start, &goals, &settings).expect("plan");
                assert!(report.solved(), "{family} {i}: {}", report.status);
                validate_path(&checker, &report.path, VALIDATION_RESOLUTION).expect("valid");
                total[k] += report.nodes;
            }
        }
    }
    println!("nodes: balanced {}, in turn {}", total[0], total[1]);
    assert!(
        4 * total[0] < total[1],
        "balanced trees grew {} nodes, trees in turn {}",
        total[0],
        total[1]
    );
}

/// Dynamic-domain sampling against none, on the first problems of three families: most steps
/// toward samples there fail (against shelves, bars and box walls), and with domains the nodes
/// that failed stop taking the samples behind their obstacles, so fewer steps are tested (on
/// all 696 problems, 54% fewer).
#[test]
fn dynamic_domains_test_fewer_steps_on_motion_bench_maker() {
    let problems = match mbm_problems() {
        Ok(p) => p,
        Err(reason) => {
            println!("SKIP dynamic_domains_test_fewer_steps_on_motion_bench_maker: {reason}");
            return;
        }
    };
    let mut steps = [0usize; 2];
    for family in ["bookshelf_small_panda", "cage_panda", "box_panda"] {
        for i in 1..=6 {
            let (checker, start, goals) = mbm_problem(&problems, family, i);
            for (k, domain_radius) in [0.0, copa_plan::DEFAULT_DOMAIN_RADIUS]
                .into_iter()
                .enumerate()
            {
                let settings = PlannerSettings {
                    seed: 1,
                    domain_radius,
                    max_time: Duration::from_secs(20),
                    ..PlannerSettings::default()
                };
                let report = rrt_connect(&checker, &start, &goals, &settings).expect("plan");
                assert!(report.solved(), "{family} {i}: {}", report.status);
                validate_path(&checker, &report.path, VALIDATION_RESOLUTION).expect("valid");
                if k == 0 {
                    assert_eq!(
                        report.redrawn, 0,
                        "{family} {i}: drawn again with domains off"
                    );
                }
                steps[k] += report.steps;
            }
        }
    }
    println!("steps tested: domains off {}, on {}", steps[0], steps[1]);
    assert!(
        4 * steps[1] < 3 * steps[0],
        "with domains {} steps were tested, without {}",
        steps[1],
        steps[0]
    );
}
