//! The robot model against the Panda's published kinematics, the official description (when the
//! developers' shared data is present), finite differences, and round trips.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
use std::path::PathBuf;

use copa_geom::lie::so3;
use copa_robot::mesh::TriMesh;
use copa_robot::{
    Chain, CollisionSpheres, IkMode, IkSettings, IkSolver, IkStatus, Robot, RobotError,
    SelfCollision, Srdf,
};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn panda_dir() -> PathBuf {
    root().join("fixtures/robots/panda")
}

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("COPA_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared"));
    dir.join("data/robots/panda-official")
        .is_dir()
        .then_some(dir)
}

fn official() -> Option<PathBuf> {
    shared().map(|d| d.join("data/robots/panda-official"))
}

fn panda() -> Robot {
    Robot::from_urdf_file(panda_dir().join("panda.urdf")).expect("the shipped Panda URDF loads")
}

fn arm(robot: &Robot) -> Chain {
    Chain::new(robot, "panda_link0", "panda_hand_tcp").expect("arm chain")
}

fn random_q(chain: &Chain, rng: &mut Pcg64Mcg) -> Vec<f64> {
    chain.random_configuration(rng)
}

#[test]
fn random_configurations_lie_within_the_limits_and_repeat_with_the_seed() {
    let chain = arm(&panda());
    let draw = |seed| {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        (0..200)
            .map(|_| chain.random_configuration(&mut rng))
            .collect::<Vec<_>>()
    };
    let qs = draw(3);
    assert_eq!(qs, draw(3));
    assert_ne!(qs, draw(4));
    for q in &qs {
        assert_eq!(q.len(), 7);
        for (k, x) in q.iter().enumerate() {
            assert!(
                chain.lower()[k] <= *x && *x <= chain.upper()[k],
                "joint {k}: {x}"
            );
        }
    }
    // They spread over the range, not around one value: each joint's draws span most of it.
    for k in 0..7 {
        let (lo, hi) = (chain.lower()[k], chain.upper()[k]);
        let min = qs.iter().map(|q| q[k]).fold(f64::INFINITY, f64::min);
        let max = qs.iter().map(|q| q[k]).fold(f64::NEG_INFINITY, f64::max);
        assert!(max - min > 0.8 * (hi - lo), "joint {k} spans {min}..{max}");
    }
}

fn iso(r: Matrix3<f64>, t: Vector3<f64>) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(Translation3::from(t), Rotation3::from_matrix_unchecked(r))
}

/// Craig's modified DH: `Rx(alpha) Tx(a) Rz(theta) Tz(d)`.
fn mdh(a: f64, d: f64, alpha: f64, theta: f64) -> IsometryMatrix3<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), alpha);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
    let tx = IsometryMatrix3::from_parts(Translation3::new(a, 0.0, 0.0), Rotation3::identity());
    let tz = IsometryMatrix3::from_parts(Translation3::new(0.0, 0.0, d), Rotation3::identity());
    IsometryMatrix3::from_parts(Translation3::identity(), rx)
        * tx
        * IsometryMatrix3::from_parts(Translation3::identity(), rz)
        * tz
}

/// The flange and TCP poses from the DH table of the Panda's published facts.
fn dh_panda(q: &[f64]) -> (IsometryMatrix3<f64>, IsometryMatrix3<f64>) {
    let table = [
        (0.0, 0.333, 0.0),
        (0.0, 0.0, -FRAC_PI_2),
        (0.0, 0.316, FRAC_PI_2),
        (0.0825, 0.0, FRAC_PI_2),
        (-0.0825, 0.384, -FRAC_PI_2),
        (0.0, 0.0, FRAC_PI_2),
        (0.088, 0.0, FRAC_PI_2),
    ];
    let mut t = IsometryMatrix3::identity();
    for (k, &(a, d, alpha)) in table.iter().enumerate() {
        t *= mdh(a, d, alpha, q[k]);
    }
    let flange = t * mdh(0.0, 0.107, 0.0, 0.0);
    let tcp = flange * mdh(0.0, 0.0, 0.0, -FRAC_PI_4) * mdh(0.0, 0.1034, 0.0, 0.0);
    (flange, tcp)
}

fn pose_gap(a: &IsometryMatrix3<f64>, b: &IsometryMatrix3<f64>) -> f64 {
    let dr = (a.rotation.matrix() - b.rotation.matrix()).abs().max();
    let dt = (a.translation.vector - b.translation.vector).abs().max();
    dr.max(dt)
}

#[test]
fn shipped_panda_has_the_published_limits_and_ready_state() {
    let robot = panda();
    let chain = arm(&robot);
    assert_eq!(chain.dof(), 7);
    let lower = [
        -2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973,
    ];
    let upper = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973];
    let velocity = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
    assert_eq!(chain.lower(), lower);
    assert_eq!(chain.upper(), upper);
    assert_eq!(chain.velocity_limits(), velocity);
    let effort: Vec<f64> = chain
        .joint_indices()
        .iter()
        .map(|&j| robot.joints()[j].limits.effort)
        .collect();
    assert_eq!(effort, [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]);
    // The two fingers: one active prismatic joint, the other mimics it.
    assert_eq!(robot.active_joints().len(), 8);
    let f2 = robot.joint_index("panda_finger_joint2").expect("finger 2");
    let mimic = robot.joints()[f2].mimic.expect("finger 2 mimics");
    assert_eq!(robot.joints()[mimic.target].name, "panda_finger_joint1");

    let srdf = Srdf::from_file(&panda_dir().join("panda.srdf")).expect("SRDF");
    srdf.validate(&robot)
        .expect("SRDF names only known links and joints");
    let ready = srdf.state("ready").expect("ready state");
    assert_eq!(
        ready
            .values_of(chain.joint_names())
            .expect("all arm joints"),
        READY
    );
    assert!(srdf.disabled_collisions.len() > 20);
}

#[test]
fn fk_equals_the_modified_dh_chain_at_1000_configurations() {
    let robot = panda();
    let chain = arm(&robot);
    let flange_chain = Chain::new(&robot, "panda_link0", "panda_link8").expect("flange chain");
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let q = random_q(&chain, &mut rng);
        let (flange, tcp) = dh_panda(&q);
        worst = worst
            .max(pose_gap(&chain.fk(&q).expect("fk"), &tcp))
            .max(pose_gap(&flange_chain.fk(&q).expect("fk"), &flange));
        // The per-link poses end at the same TCP.
        let links = chain.link_poses(&q).expect("link poses");
        worst = worst.max(pose_gap(links.last().expect("tcp"), &tcp));
    }
    assert!(worst < 1e-9, "worst gap {worst}");
}

#[test]
fn fk_agrees_with_the_official_urdf() {
    let Some(dir) = official() else {
        println!("SKIP fk_agrees_with_the_official_urdf: the shared data folder is absent");
        return;
    };
    let ours = panda();
    let theirs = Robot::from_urdf_file(dir.join("urdf/panda.urdf")).expect("official URDF");
    let a = arm(&ours);
    let b = arm(&theirs);
    assert_eq!(a.joint_names(), b.joint_names());
    assert_eq!(a.lower(), b.lower());
    assert_eq!(a.upper(), b.upper());
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let mut worst = 0.0f64;
    for _ in 0..1000 {
        let q = random_q(&a, &mut rng);
        worst = worst.max(pose_gap(&a.fk(&q).expect("fk"), &b.fk(&q).expect("fk")));
        // Every link, fingers included, at a random opening.
        let mut active = q.clone();
        active.push(rng.random_range(0.0..0.04));
        let pa = ours.link_poses(&active).expect("poses");
        let pb = theirs.link_poses(&active).expect("poses");
        for (k, link) in ours.links().iter().enumerate() {
            let kb = theirs.link_index(&link.name).expect("same links");
            let gap = (pa[k].to_homogeneous() - pb[kb].to_homogeneous())
                .abs()
                .max();
            worst = worst.max(gap);
        }
    }
    assert!(worst < 1e-9, "worst gap {worst}");
}

#[test]
fn jacobian_matches_finite_differences() {
    let robot = panda();
    let chain = arm(&robot);
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let h = 1e-6;
    for _ in 0..100 {
        let q = random_q(&chain, &mut rng);
        let j = chain.jacobian(&q).expect("jacobian");
        let t0 = chain.fk(&q).expect("fk");
        assert_eq!(
            pose_gap(&t0, &chain.jacobian_into(&q, &mut j.clone()).expect("jac")),
            0.0
        );
        for k in 0..7 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (tp, tm) = (chain.fk(&qp).expect("fk"), chain.fk(&qm).expect("fk"));
            let w = so3::log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            for r in 0..3 {
                assert!((j[(r, k)] - w[r]).abs() < 1e-7, "omega row {r} col {k}");
                assert!((j[(r + 3, k)] - v[r]).abs() < 1e-7, "v row {r} col {k}");
            }
        }
        assert!(chain.manipulability(&q).expect("m") >= 0.0);
    }
    // At the zero configuration joints 1, 3, 5 and 7 line up: a singular Jacobian.
    let m0 = chain
        .manipulability(&[0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0])
        .expect("m");
    let m_ready = chain.manipulability(&READY).expect("m");
    assert!(m0 < 1e-2 * m_ready, "{m0} vs {m_ready}");
}

#[test]
fn ik_round_trips_within_tolerance_and_limits() {
    let robot = panda();
    let chain = arm(&robot);
    let mut ik = IkSolver::new(chain.clone(), IkSettings::tries(500)).expect("solver");
    let mid = chain.mid_limits();
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    for _ in 0..200 {
        let q = random_q(&chain, &mut rng);
        let target = chain.fk(&q).expect("fk");
        let report = ik.solve(&target, &mid).expect("solve");
        assert_eq!(report.status, IkStatus::Converged, "{report:?}");
        assert!(chain.within_limits(&report.q), "{:?}", report.q);
        let reached = chain.fk(&report.q).expect("fk");
        let (angle, dist) = copa_geom::lie::se3::distance(&to_iso(&reached), &to_iso(&target));
        assert!(dist <= 1e-5 && angle <= 1e-5, "{dist} {angle}");
        assert!((report.position_error - dist).abs() < 1e-9);
    }
}

fn to_iso(t: &IsometryMatrix3<f64>) -> nalgebra::Isometry3<f64> {
    nalgebra::Isometry3::from_parts(
        t.translation,
        nalgebra::UnitQuaternion::from_rotation_matrix(&t.rotation),
    )
}

#[test]
fn ik_nearest_to_seed_and_distinct_solutions() {
    let robot = panda();
    let chain = arm(&robot);
    let q = READY.to_vec();
    let target = chain.fk(&q).expect("fk");
    let mut seed = q.clone();
    seed[0] += 0.05;
    seed[2] -= 0.05;
    let settings = IkSettings {
        mode: IkMode::NearestToSeed,
        max_solutions: 8,
        ..IkSettings::tries(40)
    };
    let mut ik = IkSolver::new(chain.clone(), settings).expect("solver");
    let report = ik.solve(&target, &seed).expect("solve");
    assert!(report.converged());
    assert_eq!(report.tries, 40);
    assert!(
        report.solutions.len() >= 2,
        "{} solutions",
        report.solutions.len()
    );
    assert_eq!(report.solutions[0], report.q);
    let d = |a: &[f64]| {
        a.iter()
            .zip(&seed)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
    };
    for s in &report.solutions {
        assert!(chain.within_limits(s));
        assert!(d(s) >= d(&report.q));
    }
    // The redundant arm has a self-motion; the nearest solution stays near the seed.
    assert!(d(&report.q).sqrt() < 0.2, "{:?}", report.q);
    // The same seed and settings give the same answer.
    assert_eq!(ik.solve(&target, &seed).expect("solve").q, report.q);
}

#[test]
fn ik_never_returns_configurations_outside_the_limits() {
    let robot = panda();
    let chain = arm(&robot);
    let mut ik = IkSolver::new(chain.clone(), IkSettings::tries(20)).expect("solver");
    // Out of reach: 2 m away.
    let far = IsometryMatrix3::from_parts(Translation3::new(2.0, 0.0, 0.5), Rotation3::identity());
    let report = ik.solve(&far, &chain.mid_limits()).expect("solve");
    assert_eq!(report.status, IkStatus::MaxTries);
    assert_eq!(report.tries, 20);
    assert!(chain.within_limits(&report.q));
    assert!(report.position_error > 1.0);
    match report.solution() {
        Err(RobotError::IkFailed {
            tries,
            position_error,
            ..
        }) => {
            assert_eq!(tries, 20);
            assert!(position_error > 1.0);
        }
        other => panic!("expected IkFailed, got {other:?}"),
    }
    // Seeds outside the limits are clamped, and random targets near the limits stay inside.
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    for _ in 0..50 {
        let mut q = random_q(&chain, &mut rng);
        q[3] = chain.upper()[3];
        q[5] = chain.lower()[5];
        let target = chain.fk(&q).expect("fk");
        let seed = vec![10.0; 7];
        let report = ik.solve(&target, &seed).expect("solve");
        assert!(chain.within_limits(&report.q), "{:?}", report.q);
        for s in &report.solutions {
            assert!(chain.within_limits(s));
        }
    }
    assert!(matches!(
        ik.solve(&far, &[0.0; 3]),
        Err(RobotError::WrongDof {
            expected: 7,
            got: 3
        })
    ));
    assert!(
        IkSolver::new(
            chain,
            IkSettings {
                position_tolerance: -1.0,
                ..IkSettings::default()
            }
        )
        .is_err()
    );
}

fn shipped_spheres() -> CollisionSpheres {
    CollisionSpheres::from_file(&panda_dir().join("collision_spheres.json")).expect("spheres")
}

#[test]
fn shipped_spheres_contain_every_official_mesh_vertex() {
    let spheres = shipped_spheres();
    let Some(dir) = official() else {
        println!(
            "SKIP shipped_spheres_contain_every_official_mesh_vertex: the shared data folder is absent"
        );
        return;
    };
    let robot = panda();
    let mut worst_reported = 0.0f64;
    let mut worst_bound = 0.0f64;
    let mut checked = 0;
    for link in robot.links() {
        for c in &link.collision {
            let copa_robot::Shape::Mesh { filename, .. } = &c.shape else {
                continue;
            };
            let name = filename.rsplit('/').next().expect("file name");
            let mesh =
                TriMesh::from_stl_file(&dir.join("meshes-collision").join(name)).expect("mesh");
            let ls = spheres.link(&link.name).expect("link has spheres");
            // Beyond the vertices: seeded random points on every triangle.
            let mut posed = TriMesh::default();
            posed.append(&mesh, &c.link_from_shape);
            for level in [&ls.spheres, &ls.coarse] {
                assert_eq!(
                    copa_robot::fit::surface_points_outside(&posed, level, 50, 1),
                    0,
                    "{}: surface points outside",
                    link.name
                );
            }
            worst_bound = worst_bound.max(ls.excess_bound);
            for level in [&ls.spheres, &ls.coarse] {
                for v in &mesh.vertices {
                    let p = c.link_from_shape * v;
                    assert!(
                        level.iter().any(|s| s.contains(&p)),
                        "{}: vertex {p} outside",
                        link.name
                    );
                    assert!(ls.bound.contains(&p));
                    checked += 1;
                }
            }
            worst_reported = worst_reported.max(ls.worst_excess);
        }
    }
    assert!(checked > 1000);
    assert!(
        worst_reported <= spheres.tolerance + 1e-5,
        "{worst_reported}"
    );
    // The guaranteed bound holds too, and the fine level is tighter than the 3 mm clearance of
    // the closest benchmark goals.
    assert!(worst_bound <= spheres.tolerance + 1e-5, "{worst_bound}");
    assert!(spheres.tolerance < 0.003, "{}", spheres.tolerance);
    println!(
        "{} fine spheres, worst excess {worst_reported:.4} m (bound {worst_bound:.4}) over {} links",
        spheres.sphere_count(),
        spheres.links.len()
    );
}

#[test]
fn self_collision_ready_is_free_and_folded_collides() {
    let robot = panda();
    let srdf = Srdf::from_file(&panda_dir().join("panda.srdf")).expect("SRDF");
    let checker = SelfCollision::new(&robot, &shipped_spheres(), Some(&srdf)).expect("checker");
    let pairs = checker.pairs();
    assert!(
        pairs.contains(&("panda_link0", "panda_hand"))
            || pairs.contains(&("panda_hand", "panda_link0"))
    );
    assert!(
        !pairs
            .iter()
            .any(|&(a, b)| (a, b) == ("panda_link6", "panda_link7"))
    );
    let with_fingers = |q: &[f64], w: f64| {
        let mut v = q.to_vec();
        v.push(w);
        v
    };
    for w in [0.0, 0.04] {
        let report = checker
            .check_active(&robot, &with_fingers(&READY, w))
            .expect("check");
        assert!(report.is_free(), "ready collides: {:?}", report.contacts);
    }
    let report = checker
        .check_active(&robot, &with_fingers(&FOLDED, 0.04))
        .expect("check");
    assert!(!report.is_free());
    let deepest = &report.contacts[0];
    assert!(deepest.depth > 0.02, "{deepest:?}");
    println!("folded pose: {:?}", report.contacts);
}

/// Arm bent back so that the hand sits against the base (checked against the meshes below).
const FOLDED: [f64; 7] = [0.0, 1.7, 0.0, -3.0, 0.0, 0.5, 0.0];

#[test]
fn folded_pose_really_collides_on_the_official_meshes() {
    let Some(dir) = official() else {
        println!(
            "SKIP folded_pose_really_collides_on_the_official_meshes: the shared data folder is absent"
        );
        return;
    };
    let robot = panda();
    let mut active = FOLDED.to_vec();
    active.push(0.04);
    let poses = robot.link_poses(&active).expect("poses");
    let srdf = Srdf::from_file(&panda_dir().join("panda.srdf")).expect("SRDF");
    let checker = SelfCollision::new(&robot, &shipped_spheres(), Some(&srdf)).expect("checker");
    let report = checker.check(&poses).expect("check");
    let c = &report.contacts[0];
    let mesh_of = |link: &str| {
        let k = robot.link_index(link).expect("link");
        let mut m = TriMesh::default();
        for e in &robot.links()[k].collision {
            if let copa_robot::Shape::Mesh { filename, .. } = &e.shape {
                let name = filename.rsplit('/').next().expect("name");
                let part =
                    TriMesh::from_stl_file(&dir.join("meshes-collision").join(name)).expect("mesh");
                m.append(&part, &(poses[k] * e.link_from_shape));
            }
        }
        m
    };
    let (a, b) = (mesh_of(&c.link_a), mesh_of(&c.link_b));
    let inside = a.vertices.iter().filter(|v| b.contains(v)).count()
        + b.vertices.iter().filter(|v| a.contains(v)).count();
    assert!(
        inside > 0,
        "{} and {} do not interpenetrate",
        c.link_a,
        c.link_b
    );
}

#[test]
fn malformed_descriptions_are_reported_with_what_and_where() {
    let link = |n: &str| format!("<link name=\"{n}\"/>");
    let joint = |n: &str, kind: &str, p: &str, c: &str| {
        format!(
            "<joint name=\"{n}\" type=\"{kind}\"><parent link=\"{p}\"/><child link=\"{c}\"/>\
             <axis xyz=\"0 0 1\"/><limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
        )
    };
    let robot = |body: String| format!("<robot name=\"r\">\n{body}\n</robot>");
    let parse = |text: String| Robot::from_urdf_str(&text, "test.urdf");

    let e = parse("<robot name=\"r\">\n<link name=\"a\">\n</robot>".into()).expect_err("bad xml");
    assert!(matches!(e, RobotError::Xml { line: 3, .. }), "{e}");
    assert!(e.to_string().starts_with("test.urdf:3:"), "{e}");

    let e = parse(robot(format!(
        "{}\n{}",
        link("a"),
        joint("j", "revolute", "a", "b")
    )))
    .expect_err("missing");
    assert!(
        matches!(&e, RobotError::MissingLink { link, joint, line: 3, .. } if link == "b" && joint == "j"),
        "{e}"
    );

    let e = parse(robot(format!("{}\n{}", link("a"), link("a")))).expect_err("dup");
    assert!(
        matches!(&e, RobotError::Duplicate { name, element: "link", .. } if name == "a"),
        "{e}"
    );

    let e = parse(robot(format!(
        "{}{}{}\n{}\n{}\n{}",
        link("a"),
        link("b"),
        link("c"),
        joint("j1", "revolute", "a", "b"),
        joint("j2", "revolute", "b", "c"),
        joint("j3", "revolute", "a", "c")
    )))
    .expect_err("loop");
    assert!(
        matches!(&e, RobotError::NotATree { message, .. } if message.contains("`c`")),
        "{e}"
    );

    let e = parse(robot(format!(
        "{}{}\n{}",
        link("a"),
        link("b"),
        joint("j", "floating", "a", "b")
    )))
    .expect_err("floating");
    assert!(
        matches!(&e, RobotError::UnsupportedJoint { kind, line: 3, .. } if kind == "floating"),
        "{e}"
    );

    let e = parse(robot(format!(
        "{}{}\n{}",
        link("a"),
        link("b"),
        joint("j", "hinge", "a", "b")
    )))
    .expect_err("hinge");
    assert!(
        matches!(&e, RobotError::UnsupportedJoint { kind, .. } if kind == "hinge"),
        "{e}"
    );

    let r = panda();
    assert!(matches!(
        Chain::new(&r, "panda_link0", "nope"),
        Err(RobotError::UnknownLink { .. })
    ));
    assert!(matches!(
        Chain::new(&r, "panda_hand", "panda_link3"),
        Err(RobotError::NotAChain { .. })
    ));
    // The right finger mimics the left one, which is not on the hand -> right finger chain.
    assert!(matches!(
        Chain::new(&r, "panda_hand", "panda_rightfinger"),
        Err(RobotError::BadMimic { .. })
    ));
    assert!(matches!(
        arm(&r).fk(&[0.0; 6]),
        Err(RobotError::WrongDof {
            expected: 7,
            got: 6
        })
    ));
    let e = CollisionSpheres::from_json_str("{\"format\": 3}", "s.json").expect_err("bad spheres");
    assert!(e.to_string().starts_with("s.json:"), "{e}");
    // A link given twice (which of its entries would hold?) is refused, naming it.
    let link = |name: &str| {
        format!(
            r#"{{"link": "{name}", "bound": [0, 0, 0, 0.1], "coarse": [[0, 0, 0, 0.1]], "coarse_excess": 0,
                "spheres": [[0, 0, 0, 0.1]], "worst_excess": 0, "mesh_vertices": 0}}"#
        )
    };
    let file = |links: &[String]| {
        format!(
            r#"{{"format": "copa-collision-spheres/1", "robot": "r", "tolerance": 0.01, "links": [{}]}}"#,
            links.join(", ")
        )
    };
    CollisionSpheres::from_json_str(&file(&[link("a"), link("b")]), "s.json").expect("two links");
    let e = CollisionSpheres::from_json_str(&file(&[link("a"), link("b"), link("a")]), "s.json")
        .expect_err("a link twice");
    assert!(e.to_string().contains("link a has two entries"), "{e}");
    let e = Srdf::from_str(
        "<robot>\n<disable_collisions link1=\"a\"/>\n</robot>",
        "x.srdf",
    )
    .expect_err("srdf");
    assert!(matches!(e, RobotError::Srdf { line: 2, .. }), "{e}");
}

#[test]
fn prismatic_and_mimic_joints_on_a_chain() {
    let urdf = r#"<robot name="gantry">
      <link name="base"/><link name="carriage"/><link name="arm"/><link name="tool"/>
      <joint name="slide" type="prismatic">
        <parent link="base"/><child link="carriage"/><axis xyz="1 0 0"/>
        <limit lower="0" upper="1" effort="1" velocity="1"/>
      </joint>
      <joint name="follow" type="revolute">
        <parent link="carriage"/><child link="arm"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
        <limit lower="-10" upper="10" effort="1" velocity="1"/>
        <mimic joint="slide" multiplier="2" offset="0.1"/>
      </joint>
      <joint name="wrist" type="continuous">
        <parent link="arm"/><child link="tool"/><origin xyz="0.3 0 0"/><axis xyz="0 0 -1"/>
      </joint>
    </robot>"#;
    let robot = Robot::from_urdf_str(urdf, "gantry.urdf").expect("gantry");
    let chain = Chain::new(&robot, "base", "tool").expect("chain");
    assert_eq!(chain.joint_names(), ["slide", "wrist"]);
    assert!(chain.continuous()[1] && chain.lower()[1].is_infinite());
    let q = [0.25, 0.4];
    let t = chain.fk(&q).expect("fk");
    // By hand: slide 0.25 along x, up 0.2, turn 0.6 about y, 0.3 along the turned x, turn -0.4 about z.
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), 2.0 * 0.25 + 0.1);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), -0.4);
    let p = Vector3::new(0.25, 0.0, 0.2) + ry * Vector3::new(0.3, 0.0, 0.0);
    assert!(pose_gap(&t, &iso((ry * rz).into_inner(), p)) < 1e-12);
    let j = chain.jacobian(&q).expect("jacobian");
    let h = 1e-6;
    for k in 0..2 {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[k] += h;
        qm[k] -= h;
        let (tp, tm) = (chain.fk(&qp).expect("fk"), chain.fk(&qm).expect("fk"));
        let w = so3::log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
        let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
        for r in 0..3 {
            assert!((j[(r, k)] - w[r]).abs() < 1e-7);
            assert!((j[(r + 3, k)] - v[r]).abs() < 1e-7);
        }
    }
}

#[test]
fn general_axes_and_turned_frames_agree_with_the_tree_poses() {
    // Axes off the coordinate axes, frames turned by arbitrary and quarter turns, fixed joints in
    // between and a turned tool: the chain's fast paths against the plain product of the tree.
    let urdf = r#"<robot name="odd">
      <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <link name="e"/><link name="tool"/>
      <joint name="j1" type="revolute">
        <parent link="base"/><child link="a"/><origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/>
        <axis xyz="1 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
      </joint>
      <joint name="j2" type="revolute">
        <parent link="a"/><child link="b"/><origin xyz="0 0 0.25" rpy="1.5707963267948966 0 0"/>
        <axis xyz="0 0 -1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
      </joint>
      <joint name="fixed1" type="fixed">
        <parent link="b"/><child link="c"/><origin xyz="0.05 -0.02 0.1" rpy="0 1.5707963267948966 0"/>
      </joint>
      <joint name="j3" type="prismatic">
        <parent link="c"/><child link="d"/><origin xyz="0 0.1 0" rpy="0 0 0.4"/>
        <axis xyz="0.2 -0.5 1"/><limit lower="0" upper="0.3" effort="1" velocity="1"/>
      </joint>
      <joint name="j4" type="continuous">
        <parent link="d"/><child link="e"/><origin xyz="0 0 0.12" rpy="-1.5707963267948966 0 3.141592653589793"/>
        <axis xyz="0 1 0"/>
      </joint>
      <joint name="tool_mount" type="fixed">
        <parent link="e"/><child link="tool"/><origin xyz="0.01 0.02 0.15" rpy="0 0 -0.7"/>
      </joint>
    </robot>"#;
    let robot = Robot::from_urdf_str(urdf, "odd.urdf").expect("odd robot");
    let chain = Chain::new(&robot, "base", "tool").expect("chain");
    assert_eq!(chain.dof(), 4);
    let mut rng = Pcg64Mcg::seed_from_u64(21);
    let h = 1e-6;
    for _ in 0..200 {
        let q: Vec<f64> = vec![
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(0.0..0.3),
            rng.random_range(-10.0..10.0),
        ];
        let tree = robot.link_poses(&q).expect("tree poses");
        let tree_of = |name: &str| {
            let t = tree[robot.link_index(name).expect("link")];
            iso(
                t.rotation.to_rotation_matrix().into_inner(),
                t.translation.vector,
            )
        };
        assert!(pose_gap(&chain.fk(&q).expect("fk"), &tree_of("tool")) < 1e-12);
        let links = chain.link_poses(&q).expect("link poses");
        for (pose, name) in links.iter().zip(chain.link_names()) {
            assert!(pose_gap(pose, &tree_of(name)) < 1e-12, "{name}");
        }
        let j = chain.jacobian(&q).expect("jacobian");
        for k in 0..4 {
            let (mut qp, mut qm) = (q.clone(), q.clone());
            qp[k] += h;
            qm[k] -= h;
            let (tp, tm) = (chain.fk(&qp).expect("fk"), chain.fk(&qm).expect("fk"));
            let w = so3::log(&(tp.rotation * tm.rotation.inverse())) / (2.0 * h);
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            for r in 0..3 {
                assert!((j[(r, k)] - w[r]).abs() < 1e-7, "omega row {r} col {k}");
                assert!((j[(r + 3, k)] - v[r]).abs() < 1e-7, "v row {r} col {k}");
            }
        }
    }
}

#[test]
fn ik_budget_on_the_thread_clock_ends_the_search() {
    let robot = panda();
    let chain = arm(&robot);
    let far = IsometryMatrix3::from_parts(Translation3::new(2.0, 0.0, 0.5), Rotation3::identity());
    for clock in [
        copa_robot::BudgetClock::ThreadCpu,
        copa_robot::BudgetClock::Wall,
    ] {
        let settings = IkSettings {
            max_tries: usize::MAX,
            time_budget: Some(std::time::Duration::from_millis(2)),
            budget_clock: clock,
            ..IkSettings::default()
        };
        let mut ik = IkSolver::new(chain.clone(), settings).expect("solver");
        let report = ik.solve(&far, &chain.mid_limits()).expect("solve");
        assert_eq!(report.status, IkStatus::Timeout, "{clock:?}");
        assert!(report.tries > 1 && chain.within_limits(&report.q));
    }
    assert_eq!(
        IkSettings::trac_ik_protocol().budget_clock,
        copa_robot::BudgetClock::ThreadCpu
    );
}
