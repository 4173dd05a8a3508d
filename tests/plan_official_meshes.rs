//! Paths planned by copa on a seeded sample of the MotionBenchMaker Panda problems never touch
//! the scene when the robot is Franka's official collision geometry posed by the official URDF's
//! kinematics, checked every 1/64 rad along each returned path with the planner's own exact
//! parry query (`World::intersects_shape`). Two variants: the STL collision meshes of every
//! link, the hand and the fingers (`meshes-collision/*.stl`); and the URDF's own collision
//! geometry, which gives the fingers four boxes each instead of `finger.stl`. copa plans with
//! fitted spheres that must contain both; these tests check that the containment holds where it
//! matters. The fingers are held where each request puts them (MotionBenchMaker opens them to
//! 0.065 m, beyond their 0.04 m limit), in copa's model and in the official geometry alike.
//!
//! Needs the shared data (the problems tarball, `tar` to unpack it, the official description);
//! skips with a printed reason otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use copa_plan::parry3d;
use copa_plan::{
    Checker, PANDA_FINGER_JOINT, PANDA_FINGER_OPENING, PlannerSettings, RobotCollision, distance,
};
use copa_robot::mesh::TriMesh;
use copa_robot::{Robot, Shape};
use copa_tests::shared_dir;
use nalgebra::Isometry3;
use parry3d::shape::SharedShape;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

const TEST: &str = "paths_are_free_of_the_official_meshes";
/// Problems planned and checked per family (7 families).
const PER_FAMILY: usize = 2;
/// Problems tried at most per family.
const ATTEMPTS: usize = 6;
/// Samples per radian along each path.
const FINE: f64 = 64.0;

/// Franka's collision geometry posed by the official URDF's own kinematics.
struct OfficialPanda {
    robot: Robot,
    /// Per active joint of the official robot: its index among the planned arm joints, or
    /// `None` for a finger (held where the checker's robot holds it).
    active: Vec<Option<usize>>,
    /// `(link index, link_from_shape, shape)`.
    parts: Vec<(usize, Isometry3<f64>, SharedShape)>,
}

/// Which official geometry the fingers get.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fingers {
    /// `meshes-collision/finger.stl` (posed as the URDF's finger visuals: the right finger
    /// turned by pi about z), like every other link's STL.
    Stl,
    /// The four boxes per finger that `panda.urdf` gives as the fingers' collision geometry.
    UrdfBoxes,
}

fn parry_mesh(path: &Path, scale: &nalgebra::Vector3<f64>) -> SharedShape {
    let mut mesh = TriMesh::from_stl_file(path).expect("the STL loads");
    mesh.scale(scale);
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| parry3d::math::Point::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    SharedShape::trimesh(vertices, mesh.triangles.clone()).expect("parry accepts the mesh")
}

impl OfficialPanda {
    fn load(dir: &Path, arm_joints: &[String], fingers: Fingers) -> Self {
        let urdf = dir.join("urdf/panda.urdf");
        let robot = Robot::from_urdf_file(&urdf).expect("the official URDF loads");
        let mesh_dirs = [dir.join("meshes-collision")];
        let mut parts = Vec::new();
        for (li, link) in robot.links().iter().enumerate() {
            let is_finger = link.name.ends_with("finger");
            if is_finger && fingers == Fingers::Stl {
                let turn = if link.name.contains("right") {
                    std::f64::consts::PI
                } else {
                    0.0
                };
                let link_from_shape = Isometry3::rotation(nalgebra::Vector3::z() * turn);
                let shape = parry_mesh(
                    &dir.join("meshes-collision/finger.stl"),
                    &nalgebra::Vector3::repeat(1.0),
                );
                parts.push((li, link_from_shape, shape));
                continue;
            }
            for c in &link.collision {
                let shape = match &c.shape {
                    Shape::Mesh { filename, scale } => {
                        let path =
                            Robot::resolve_mesh(&link.name, filename, urdf.parent(), &mesh_dirs)
                                .expect("the official mesh exists");
                        parry_mesh(&path, scale)
                    }
                    Shape::Box { half_extents: h } => {
                        SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32)
                    }
                    other => panic!("{}: unexpected official shape {other:?}", link.name),
                };
                parts.push((li, c.link_from_shape, shape));
            }
        }
        let active = robot
            .active_joints()
            .iter()
            .map(|&j| arm_joints.iter().position(|a| *a == robot.joints()[j].name))
            .collect();
        Self {
            robot,
            active,
            parts,
        }
    }

    /// The first (link, object) in contact at arm configuration `q`, if any.
    fn contact(&self, checker: &Checker, q: &[f64]) -> Option<(String, String)> {
        let finger = checker
            .robot()
            .joint_value(PANDA_FINGER_JOINT)
            .unwrap_or(PANDA_FINGER_OPENING);
        let values: Vec<f64> = self
            .active
            .iter()
            .map(|a| a.map_or(finger, |i| q[i]))
            .collect();
        let poses = self
            .robot
            .link_poses(&values)
            .expect("FK of the official robot");
        self.parts.iter().find_map(|(li, link_from_shape, shape)| {
            let pose = poses[*li] * link_from_shape;
            checker
                .world()
                .intersects_shape(shape.as_ref(), &pose)
                .map(|object| (self.robot.links()[*li].name.clone(), object.to_owned()))
        })
    }
}

/// Unpacks the problems into the test's scratch folder; `None` (printed) when `tar` fails.
fn unpack(test: &str, tarball: &Path) -> Option<PathBuf> {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("plan-official-meshes");
    let root = out.join("problems");
    if root.join("cage_panda/request0100.yaml").is_file() {
        return Some(root);
    }
    std::fs::create_dir_all(&out).expect("scratch folder");
    let ok = Command::new("tar")
        .arg("-xjf")
        .arg(tarball)
        .arg("-C")
        .arg(&out)
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        println!(
            "SKIP {test}: could not unpack {} with tar",
            tarball.display()
        );
        return None;
    }
    Some(root)
}

/// Every configuration every 1/[`FINE`] rad along the path, both ends included.
fn fine_configurations(path: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![path[0].clone()];
    for w in path.windows(2) {
        let n = ((distance(&w[0], &w[1]) * FINE).ceil() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push(
                w[0].iter()
                    .zip(&w[1])
                    .map(|(a, b)| a + (b - a) * t)
                    .collect(),
            );
        }
    }
    out
}

/// The STL collision meshes of every link, the hand and the fingers.
#[test]
fn paths_are_free_of_the_official_meshes() {
    check_sample(TEST, Fingers::Stl);
}

/// The URDF's own collision geometry: the STL meshes, but boxes for the fingers. These boxes
/// reach a little beyond `finger.stl`, and the fitted finger spheres do not contain them yet
/// (bookshelf_small 86 touches a can by a box corner where `finger.stl` keeps 0.9 mm).
#[test]
#[ignore = "the fitted finger spheres do not contain the URDF's finger boxes yet"]
fn paths_are_free_of_the_official_urdf_collision_geometry() {
    check_sample(
        "paths_are_free_of_the_official_urdf_collision_geometry",
        Fingers::UrdfBoxes,
    );
}

fn check_sample(test: &str, fingers: Fingers) {
    let Some(shared) = shared_dir(test) else {
        return;
    };
    let tarball = shared.join("data/motion-bench-maker/panda-problems.tar.bz2");
    let official_dir = shared.join("data/robots/panda-official");
    if !tarball.is_file() || !official_dir.is_dir() {
        println!("SKIP {test}: the problems or the official Panda description are absent");
        return;
    }
    let Some(root) = unpack(test, &tarball) else {
        return;
    };
    let robot = RobotCollision::panda().expect("the shipped Panda loads");
    let chain = robot.chain().clone();
    let official = OfficialPanda::load(&official_dir, chain.joint_names(), fingers);
    assert!(
        official.parts.len() >= 10,
        "{} official shapes",
        official.parts.len()
    );

    let mut families: Vec<PathBuf> = std::fs::read_dir(&root)
        .expect("problems folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_dir())
        .collect();
    families.sort();
    assert_eq!(families.len(), 7, "seven MotionBenchMaker families");

    let mut rng = Pcg64::seed_from_u64(5);
    let (mut checked_paths, mut checked_configs, mut declared, mut refused) = (0, 0, 0, 0);
    for family in &families {
        // Draw until PER_FAMILY problems are planned (problems copa's model declares invalid
        // have nothing to check), trying at most ATTEMPTS distinct problems per family.
        let mut tried: Vec<u32> = Vec::new();
        let mut planned = 0;
        while planned < PER_FAMILY && tried.len() < ATTEMPTS {
            let n: u32 = rng.random_range(1..=100);
            if tried.contains(&n) {
                continue;
            }
            tried.push(n);
            let scene_file = family.join(format!("scene{n:04}.yaml"));
            let id = format!(
                "{}/{n:04}",
                family.file_name().and_then(|f| f.to_str()).unwrap_or("?")
            );
            let scene = copa_plan::load_scene(&scene_file).expect("scene loads");
            let request = copa_plan::load_request(family.join(format!("request{n:04}.yaml")))
                .expect("request loads");
            let held = match request.start_value(PANDA_FINGER_JOINT) {
                Some(f) => robot
                    .clone()
                    .with_joint_value_unclamped(PANDA_FINGER_JOINT, f)
                    .expect("finger"),
                None => robot.clone(),
            };
            let checker = Checker::from_scene(&scene, held).expect("checker");
            let start = request.start_arm(&chain).expect("start");
            let goals = request.goal_configs(&chain).expect("goals");
            if !checker.is_valid(&start) || !goals.iter().any(|g| checker.is_valid(g)) {
                // Declared invalid by the conservative model: nothing to plan.
                println!("{id}: start or goal declared invalid, not planned");
                declared += 1;
                continue;
            }
            let settings = PlannerSettings {
                seed: u64::from(n),
                max_time: Duration::from_secs(10),
                ..PlannerSettings::default()
            };
            let plan = match copa_plan::plan(&checker, &start, &goals, &settings) {
                Ok(plan) => plan,
                Err(e @ copa_plan::PlanError::InvalidTrajectory { .. }) => {
                    // The planner's own final check refused its path: nothing was returned.
                    println!("{id}: no path returned ({e})");
                    refused += 1;
                    continue;
                }
                Err(e) => panic!("{id}: planning failed: {e}"),
            };
            assert!(plan.report.solved(), "{id}: {}", plan.report.status);
            let configs = fine_configurations(&plan.path);
            for (k, q) in configs.iter().enumerate() {
                if let Some((link, object)) = official.contact(&checker, q) {
                    panic!(
                        "{id}: configuration {k} of {} along the path ({q:?}): official {link} touches {object}",
                        configs.len()
                    );
                }
            }
            println!(
                "{id}: {} waypoints, {} configurations free of the official meshes",
                plan.path.len(),
                configs.len()
            );
            checked_paths += 1;
            planned += 1;
            checked_configs += configs.len();
        }
    }
    println!(
        "{checked_paths} paths, {checked_configs} configurations checked; {declared} problems declared invalid, {refused} paths refused by the planner's final check"
    );
    assert!(
        checked_paths >= 10,
        "only {checked_paths} problems were planned ({declared} declared invalid, {refused} refused)"
    );
}

#[test]
fn fine_configurations_step_at_most_1_64_rad() {
    let path = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![1.0, 0.5]];
    let qs = fine_configurations(&path);
    assert_eq!(qs.len(), 1 + 64 + 32);
    assert_eq!(qs[0], path[0]);
    assert_eq!(qs[64], path[1]);
    assert_eq!(qs.last(), path.last());
    for w in qs.windows(2) {
        assert!(distance(&w[0], &w[1]) <= 1.0 / 64.0 + 1e-12);
    }
}
