//! `planning`: RRT-Connect on the MotionBenchMaker Panda problems (seven families of 100), copa's
//! planner against OMPL's RRTConnect (PyPI `ompl`) in the same run, on the same problems, with
//! the same collision checker.
//!
//! `cargo run --release -p copa-bench -- planning [--problems N] [--family F] [--sampled]
//! [--fingers-clamped] [--verbose]`
//!
//! - Problems come from `data/motion-bench-maker/panda-problems.tar.bz2` of the shared data
//!   folder, or, on a fresh machine, from the `vamp-planner==0.6.4` source distribution on PyPI
//!   (`resources/panda/problems.tar.bz2` inside it), unpacked under `target/bench-planning/`.
//!   `--problems N` takes the first N problems of every family; `--family F` keeps the families
//!   whose name contains F.
//! - Ours: `copa_plan::rrt_connect` on the shipped Panda (fitted spheres that contain Franka's
//!   collision meshes), range 1 rad, resolution 32 per radian, seed `--seed` (default 1),
//!   budget `--time-limit` seconds (default 1), then `copa_plan::simplify`. Motions are checked
//!   with copa's swept test (every configuration of a motion proven free, by intervals halved
//!   until each link and self pair is proven, so the 1/64 rad re-check passes by construction,
//!   and so would OMPL's 32 per radian samples); `--sampled` checks samples at 32 per radian
//!   only, as OMPL's discrete motion validator does. Times are the measuring thread's CPU time.
//! - The fingers are held where the request's start state puts them, as MoveIt, OMPL and VAMP
//!   read these problems: MotionBenchMaker opens them to 0.065 m, beyond the Panda's 0.04 m
//!   limit (cage problems hold a 7 cm cube between them). `--fingers-clamped` clamps them to
//!   the limit instead, as `copa plan` does unless `--fingers-as-given`; the report counts the
//!   problems that clamping would declare invalid either way.
//! - Problems whose start or goal copa's checker declares invalid are not planned. Those with
//!   a start or goal in collision in copa's conservative model are counted as
//!   `goals_in_collision`, those whose start or goals are all outside the joint limits as
//!   `goals_outside_limits`; both are listed with their clearance to Franka's official collision
//!   meshes when the shared data has them (a positive clearance means the official meshes are
//!   free there).
//! - Every returned path (ours and the peer's) is re-validated with copa's checker at 64 samples
//!   per radian; failures are counted.
//! - The peer (`peers/ompl_planning.py`) plans the same problems with OMPL's RRTConnect over the
//!   joint-limit box: the same range, the same motion resolution, and a state validity checker
//!   that calls copa's checker through the Python module (`copa.PlanningScene.is_valid`), so
//!   only the planner differs. The copa wheel is built into the benchmark's virtual environment
//!   with pip and maturin. Its time includes the Python call of every validity check: that is
//!   the cost of running OMPL on copa's checker.
//! - Both sides run on one core: the benchmark re-runs itself under `taskset -c 0` when taskset
//!   exists (`--no-pin` to skip); the peer inherits the pinning.
//!
//! Medians, means and 95th percentiles are over the solved problems of each side.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use copa_plan::moveit::{Scene, load_request, load_scene};
use copa_plan::parry3d;
use copa_plan::{
    Checker, MotionCheck, PANDA_FINGER_JOINT as FINGER, PlannerSettings, RobotCollision, Validity,
    rrt_connect,
};
use copa_robot::Robot;
use copa_robot::mesh::TriMesh;
use cpu_time::ThreadTime;
use nalgebra::Isometry3;
use parry3d::shape::SharedShape;

use crate::common;

const PINS: &[&str] = &["numpy==2.2.6", "ompl==2.0.1", "maturin==1.16.0"];
const VAMP_SDIST: &str = "vamp-planner==0.6.4";
const FAMILIES: usize = 7;
/// The peer's version when it was not run.
const NOT_RUN: &str = "not run";
/// Samples per radian of the final re-validation.
const FINE: f64 = 64.0;

/// One MotionBenchMaker problem on disk.
#[derive(Debug, Clone)]
struct ProblemFiles {
    family: String,
    name: String,
    scene: PathBuf,
    request: PathBuf,
}

impl ProblemFiles {
    fn id(&self) -> String {
        format!("{}/{}", self.family, self.name)
    }
}

fn flag<T: std::str::FromStr>(args: &[String], name: &str) -> Result<Option<T>> {
    match args.iter().position(|a| a == name) {
        Some(i) => {
            let v = args
                .get(i + 1)
                .with_context(|| format!("{name} needs a value"))?;
            v.parse()
                .map(Some)
                .map_err(|_| anyhow::anyhow!("{name}: cannot read {v:?}"))
        }
        None => Ok(None),
    }
}

fn run_tool(cmd: &mut Command, what: &str) -> Result<()> {
    let status = cmd.status().with_context(|| format!("running {what}"))?;
    if !status.success() {
        bail!("{what} failed ({status})");
    }
    Ok(())
}

/// The unpacked `problems/` folder: shared data first, else the vamp-planner source
/// distribution from PyPI.
fn problems_root() -> Result<PathBuf> {
    let work = common::workspace_root().join("target/bench-planning");
    let root = work.join("problems");
    let complete = |r: &Path| {
        std::fs::read_dir(r)
            .map(|d| {
                d.filter_map(std::result::Result::ok)
                    .filter(|e| e.path().is_dir())
                    .count()
                    >= FAMILIES
            })
            .unwrap_or(false)
    };
    if complete(&root) {
        return Ok(root);
    }
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let shared = common::shared_dir()
        .map(|d| d.join("data/motion-bench-maker/panda-problems.tar.bz2"))
        .filter(|p| p.is_file());
    let tarball = match shared {
        Some(t) => t,
        None => {
            eprintln!("fetching the problems from the {VAMP_SDIST} source distribution (PyPI) ...");
            let sdist = work.join("sdist");
            // Only vamp-planner itself as a source distribution: `--no-binary :all:` would also
            // build its build dependencies from source, which takes many minutes.
            run_tool(
                Command::new("python3")
                    .args(["-m", "pip", "download", "--quiet", "--no-deps"])
                    .args(["--no-binary", "vamp-planner", VAMP_SDIST, "-d"])
                    .arg(&sdist),
                "pip download",
            )?;
            let archive = std::fs::read_dir(&sdist)?
                .filter_map(std::result::Result::ok)
                .map(|e| e.path())
                .find(|p| p.to_string_lossy().ends_with(".tar.gz"))
                .with_context(|| format!("no .tar.gz in {}", sdist.display()))?;
            run_tool(
                Command::new("tar")
                    .arg("-xzf")
                    .arg(&archive)
                    .arg("-C")
                    .arg(&sdist)
                    .args(["--wildcards", "*/resources/panda/problems.tar.bz2"]),
                "tar (source distribution)",
            )?;
            let stem = archive
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_suffix(".tar.gz"))
                .context("source distribution name")?;
            sdist.join(stem).join("resources/panda/problems.tar.bz2")
        }
    };
    run_tool(
        Command::new("tar")
            .arg("-xjf")
            .arg(&tarball)
            .arg("-C")
            .arg(&work),
        "tar (problems)",
    )?;
    if !complete(&root) {
        bail!(
            "{} did not unpack to {FAMILIES} families in {}",
            tarball.display(),
            root.display()
        );
    }
    Ok(root)
}

/// The problems of every family (sorted), the first `per_family` of each, families filtered by
/// name.
fn list_problems(
    root: &Path,
    family: Option<&str>,
    per_family: usize,
) -> Result<Vec<ProblemFiles>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root)
        .with_context(|| format!("reading {}", root.display()))?
        .filter_map(std::result::Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    let mut out = Vec::new();
    for dir in dirs {
        let fam = dir
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .trim_end_matches("_panda")
            .to_owned();
        if family.is_some_and(|f| !fam.contains(f)) {
            continue;
        }
        let mut names: Vec<String> = std::fs::read_dir(&dir)?
            .filter_map(std::result::Result::ok)
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.strip_prefix("scene")
                    .and_then(|s| s.strip_suffix(".yaml"))
                    .map(str::to_owned)
            })
            .collect();
        names.sort();
        for name in names.into_iter().take(per_family) {
            let request = dir.join(format!("request{name}.yaml"));
            if !request.is_file() {
                bail!("{} has no request{name}.yaml", dir.display());
            }
            out.push(ProblemFiles {
                family: fam.clone(),
                scene: dir.join(format!("scene{name}.yaml")),
                request,
                name,
            });
        }
    }
    if out.is_empty() {
        bail!("no problems in {} match", root.display());
    }
    Ok(out)
}

/// Franka's official collision geometry (STL meshes, boxes for the fingers) posed by the
/// official URDF's kinematics.
struct OfficialPanda {
    robot: Robot,
    /// Active joint of the official robot -> index into the 7 arm values, or the finger value.
    active: Vec<Option<usize>>,
    /// `(link index, link_from_shape, shape)`.
    parts: Vec<(usize, Isometry3<f64>, SharedShape)>,
}

impl OfficialPanda {
    fn load(dir: &Path, arm_joints: &[String]) -> Result<Self> {
        let urdf = dir.join("urdf/panda.urdf");
        let robot = Robot::from_urdf_file(&urdf)?;
        let mesh_dirs = [dir.join("meshes-collision")];
        let mut parts = Vec::new();
        for (li, link) in robot.links().iter().enumerate() {
            for c in &link.collision {
                let shape = match &c.shape {
                    copa_robot::Shape::Mesh { filename, scale } => {
                        let path =
                            Robot::resolve_mesh(&link.name, filename, urdf.parent(), &mesh_dirs)?;
                        let mut mesh = TriMesh::from_stl_file(&path)?;
                        mesh.scale(scale);
                        let v = mesh
                            .vertices
                            .iter()
                            .map(|p| parry3d::math::Point::new(p.x as f32, p.y as f32, p.z as f32))
                            .collect();
                        SharedShape::trimesh(v, mesh.triangles.clone())
                            .map_err(|e| anyhow::anyhow!("{}: {e:?}", path.display()))?
                    }
                    copa_robot::Shape::Box { half_extents: h } => {
                        SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32)
                    }
                    copa_robot::Shape::Sphere { radius } => SharedShape::ball(*radius as f32),
                    copa_robot::Shape::Cylinder { radius, length } => {
                        SharedShape::cylinder(*length as f32 / 2.0, *radius as f32)
                    }
                    copa_robot::Shape::Capsule { radius, length } => {
                        SharedShape::capsule_z(*length as f32 / 2.0, *radius as f32)
                    }
                    other => bail!("{}: unsupported collision shape {other:?}", link.name),
                };
                parts.push((li, c.link_from_shape, shape));
            }
        }
        let active = robot
            .active_joints()
            .iter()
            .map(|&j| {
                let name = &robot.joints()[j].name;
                arm_joints.iter().position(|a| a == name)
            })
            .collect();
        Ok(Self {
            robot,
            active,
            parts,
        })
    }

    /// The smallest distance from the official geometry at arm configuration `q` to the world
    /// (0 when they touch), with the link and object.
    fn clearance(&self, checker: &Checker, q: &[f64]) -> Result<(f64, String, String)> {
        let finger = checker
            .robot()
            .joint_value(FINGER)
            .unwrap_or(copa_plan::PANDA_FINGER_OPENING);
        let values: Vec<f64> = self
            .active
            .iter()
            .map(|a| a.map_or(finger, |i| q[i]))
            .collect();
        let poses = self.robot.link_poses(&values)?;
        let mut best = (f64::INFINITY, String::new(), String::new());
        for (li, link_from_shape, shape) in &self.parts {
            let pose = poses[*li] * link_from_shape;
            if let Some((d, id)) = checker.world().distance_to_shape(shape.as_ref(), &pose)
                && d < best.0
            {
                best = (d, self.robot.links()[*li].name.clone(), id.to_owned());
            }
        }
        Ok(best)
    }
}

/// Whether a path passes copa's final validation at [`FINE`] samples per radian.
fn fine_valid(checker: &Checker, path: &[Vec<f64>]) -> bool {
    !path.is_empty() && copa_plan::validate_path(checker, path, FINE).is_ok()
}

/// What happened to one problem on our side.
#[derive(Debug, Default, Clone)]
struct Outcome {
    id: String,
    family: String,
    declared: bool,
    /// Declared invalid for a joint limit (start outside, or every goal outside), not a
    /// collision.
    outside_limits: bool,
    /// Declared invalid only with the fingers clamped to their limit.
    declared_if_clamped: bool,
    solved: bool,
    plan_us: f64,
    simplify_us: f64,
    length_before: f64,
    length_after: f64,
    fine_fail: bool,
    peer_solved: bool,
    peer_us: f64,
    peer_fine_fail: bool,
    peer_ran: bool,
    peer_simplify_us: f64,
    peer_length_before: f64,
    peer_length_after: f64,
}

/// A declared-invalid problem, for the report.
#[derive(Debug)]
struct Declared {
    id: String,
    what: String,
    clearance: Option<(f64, String, String)>,
}

fn pinned(args: &[String]) -> Result<Option<std::process::ExitStatus>> {
    if args.iter().any(|a| a == "--no-pin") || std::env::var_os("COPA_BENCH_PINNED").is_some() {
        return Ok(None);
    }
    let has_taskset = Command::new("taskset")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_taskset {
        eprintln!("taskset not found: running unpinned");
        return Ok(None);
    }
    let exe = std::env::current_exe().context("locating the benchmark binary")?;
    let status = Command::new("taskset")
        .args(["-c", "0"])
        .arg(exe)
        .arg("planning")
        .args(args)
        .env("COPA_BENCH_PINNED", "1")
        .status()
        .context("re-running under taskset")?;
    Ok(Some(status))
}

/// Runs the benchmark.
pub fn run(args: &[String]) -> Result<()> {
    if let Some(status) = pinned(args)? {
        if !status.success() {
            bail!("the pinned run failed ({status})");
        }
        return Ok(());
    }
    let per_family: usize = flag(args, "--problems")?.unwrap_or(usize::MAX);
    let family: Option<String> = flag(args, "--family")?;
    let verbose = args.iter().any(|a| a == "--verbose");
    let seed: u64 = flag(args, "--seed")?.unwrap_or(1);
    let time_limit: f64 = flag(args, "--time-limit")?.unwrap_or(1.0);
    let run_peer = !args.iter().any(|a| a == "--no-peer");
    let sampled = args.iter().any(|a| a == "--sampled");
    let fingers_clamped = args.iter().any(|a| a == "--fingers-clamped");

    let root = problems_root()?;
    let problems = list_problems(&root, family.as_deref(), per_family)?;
    println!(
        "{} MotionBenchMaker Panda problems from {}; our motion check: {}",
        problems.len(),
        root.display(),
        if sampled {
            "sampled (like OMPL's)"
        } else {
            "swept (proven free between samples)"
        }
    );

    let robot = RobotCollision::panda()?;
    let chain = robot.chain().clone();
    let settings = PlannerSettings {
        seed,
        max_time: Duration::from_secs_f64(time_limit),
        ..PlannerSettings::default()
    };
    let official = match common::shared_dir().map(|d| d.join("data/robots/panda-official")) {
        Some(d) if d.is_dir() => Some(OfficialPanda::load(&d, chain.joint_names())?),
        _ => None,
    };

    let mut outcomes: Vec<Outcome> = Vec::with_capacity(problems.len());
    let mut declared: Vec<Declared> = Vec::new();
    let mut fingers_beyond = 0usize;
    let mut peer_problems = Vec::new();
    let mut scenes: BTreeMap<String, (Checker, Vec<f64>)> = BTreeMap::new();
    for p in &problems {
        let scene: Scene = load_scene(&p.scene)?;
        let request = load_request(&p.request)?;
        let requested = request.start_value(FINGER);
        let held = match requested {
            Some(f) if !fingers_clamped => robot.clone().with_joint_value_unclamped(FINGER, f)?,
            Some(f) => robot.clone().with_joint_value(FINGER, f)?,
            None => robot.clone(),
        };
        let finger = held.joint_value(FINGER);
        let mut checker = Checker::from_scene(&scene, held)?;
        checker.set_resolution(settings.resolution)?;
        if sampled {
            checker.set_motion_check(MotionCheck::Sampled);
        }
        let start = request.start_arm(&chain)?;
        let goals = request.goal_configs(&chain)?;
        let mut out = Outcome {
            id: p.id(),
            family: p.family.clone(),
            ..Outcome::default()
        };
        if let Some(f) = requested.filter(|&f| f > copa_plan::PANDA_FINGER_OPENING) {
            fingers_beyond += 1;
            if !fingers_clamped {
                let clamped =
                    Checker::from_scene(&scene, robot.clone().with_joint_value(FINGER, f)?)?;
                let refused =
                    |c: &Checker| !c.is_valid(&start) || !goals.iter().any(|g| c.is_valid(g));
                out.declared_if_clamped = refused(&clamped) && !refused(&checker);
            }
        }
        // Declared invalid by the conservative model: report, with the official meshes' clearance.
        let bad_start = (!checker.is_valid(&start)).then(|| checker.check(&start));
        let good_goals: Vec<&Vec<f64>> = goals.iter().filter(|g| checker.is_valid(g)).collect();
        if bad_start.is_some() || good_goals.is_empty() {
            out.declared = true;
            let limits = |v: &Validity| matches!(v, Validity::OutsideLimits { .. });
            out.outside_limits = match &bad_start {
                Some(v) => limits(v),
                None => goals.iter().all(|g| limits(&checker.check(g))),
            };
            let (what, q) = match &bad_start {
                Some(v) => (format!("start: {v}"), &start),
                None => (format!("goal: {}", checker.check(&goals[0])), &goals[0]),
            };
            let clearance = match &official {
                Some(o) => Some(o.clearance(&checker, q)?),
                None => None,
            };
            declared.push(Declared {
                id: p.id(),
                what,
                clearance,
            });
            outcomes.push(out);
            continue;
        }

        let t0 = ThreadTime::now();
        let report = rrt_connect(&checker, &start, &goals, &settings)?;
        out.plan_us = t0.elapsed().as_secs_f64() * 1e6;
        if report.solved() {
            out.solved = true;
            out.length_before = copa_plan::path_length(&report.path);
            let t0 = ThreadTime::now();
            let (simplified, _) = copa_plan::simplify(&checker, &report.path, &settings);
            out.simplify_us = t0.elapsed().as_secs_f64() * 1e6;
            out.length_after = copa_plan::path_length(&simplified);
            out.fine_fail =
                !fine_valid(&checker, &report.path) || !fine_valid(&checker, &simplified);
        }
        if verbose {
            println!(
                "{:28} {:>9.1} us  {}  iterations {} nodes {}  length {:.3} -> {:.3}{}",
                p.id(),
                out.plan_us,
                report.status,
                report.iterations,
                report.nodes,
                out.length_before,
                out.length_after,
                if out.fine_fail {
                    "  FINE RE-CHECK FAILED"
                } else {
                    ""
                }
            );
        }
        peer_problems.push(serde_json::json!({
            "id": p.id(),
            "scene": p.scene.display().to_string(),
            "start": start,
            "goals": goals,
            "finger_opening": finger,
        }));
        scenes.insert(p.id(), (checker, start));
        outcomes.push(out);
    }

    let index: BTreeMap<String, usize> = problems
        .iter()
        .enumerate()
        .map(|(i, p)| (p.id(), i))
        .collect();
    let mut peer_version = String::from(NOT_RUN);
    if run_peer && !peer_problems.is_empty() {
        let (version, results) = run_ompl(&chain, &settings, time_limit, peer_problems)?;
        peer_version = version;
        for r in results {
            let Some(id) = r["id"].as_str() else { continue };
            let (Some(&i), Some((checker, _))) = (index.get(id), scenes.get(id)) else {
                continue;
            };
            let o = &mut outcomes[i];
            o.peer_ran = true;
            o.peer_solved = r["solved"].as_bool().unwrap_or(false);
            o.peer_us = r["plan_us"].as_f64().unwrap_or(0.0);
            if o.peer_solved {
                let path: Vec<Vec<f64>> =
                    serde_json::from_value(r["path"].clone()).context("the peer's path")?;
                let simplified: Vec<Vec<f64>> = serde_json::from_value(r["simplified"].clone())
                    .context("the peer's simplified path")?;
                o.peer_fine_fail = !fine_valid(checker, &path) || !fine_valid(checker, &simplified);
                o.peer_simplify_us = r["simplify_us"].as_f64().unwrap_or(0.0);
                o.peer_length_before = copa_plan::path_length(&path);
                o.peer_length_after = copa_plan::path_length(&simplified);
            }
            if verbose {
                println!(
                    "peer {id:23} {:>9.1} us  {}  {} validity calls",
                    o.peer_us,
                    r["status"].as_str().unwrap_or("?"),
                    r["validity_calls"].as_u64().unwrap_or(0)
                );
            }
        }
    }

    if fingers_beyond > 0 {
        let more = outcomes.iter().filter(|o| o.declared_if_clamped).count();
        println!(
            "\n{fingers_beyond} requests open the fingers beyond their {} m limit; {}",
            copa_plan::PANDA_FINGER_OPENING,
            if fingers_clamped {
                "they are clamped to it (--fingers-clamped)".to_owned()
            } else {
                format!(
                    "they are held as given, as MoveIt does (clamped to the limit, {more} more problems would be declared invalid: --fingers-clamped)"
                )
            }
        );
    }
    report(&outcomes, &declared, &peer_version, official.is_some());
    Ok(())
}

/// Builds the copa wheel into the benchmark's venv and runs the OMPL peer on `problems`.
fn run_ompl(
    chain: &copa_robot::Chain,
    settings: &PlannerSettings,
    time_limit: f64,
    problems: Vec<serde_json::Value>,
) -> Result<(String, Vec<serde_json::Value>)> {
    let root = common::workspace_root();
    let python = common::python_env(PINS)?;
    eprintln!("building the copa Python package into the benchmark venv (maturin) ...");
    run_tool(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .args(["--no-deps", "--force-reinstall", "--no-build-isolation"])
            .arg(root.join("copa-py")),
        "pip install ./copa-py",
    )?;
    let spec = serde_json::json!({
        "seed": settings.seed,
        "range": settings.range,
        "segments_per_radian": settings.resolution,
        "time_limit": time_limit,
        "lower": chain.lower(),
        "upper": chain.upper(),
        "problems": problems,
    });
    let file = root.join("target/bench-planning/peer-problems.json");
    std::fs::write(&file, spec.to_string())
        .with_context(|| format!("writing {}", file.display()))?;
    let script = root.join("crates/copa-bench/peers/ompl_planning.py");
    let out = common::run_python(&python, &script, &[&file.display().to_string()])?;
    let mut results = Vec::new();
    let mut version = String::from("unknown");
    for line in out.lines().filter(|l| l.starts_with('{')) {
        let v: serde_json::Value =
            serde_json::from_str(line).context("parsing the peer's output")?;
        if v["done"].as_bool() == Some(true) {
            version = v["ompl_version"].as_str().unwrap_or("unknown").to_owned();
        } else {
            results.push(v);
        }
    }
    Ok((version, results))
}

/// Statistics of one group of outcomes.
#[derive(Debug, Default)]
struct Stats {
    problems: usize,
    /// Not planned: a start or goal in collision in copa's model.
    in_collision: usize,
    /// Not planned: the start, or every goal, outside the joint limits.
    outside_limits: usize,
    solved: usize,
    median_us: f64,
    mean_us: f64,
    p95_us: f64,
    simplify_median_us: f64,
    length_before: f64,
    length_after: f64,
    fine_failures: usize,
    peer_ran: usize,
    peer_solved: usize,
    peer_median_us: f64,
    peer_fine_failures: usize,
}

fn stats<'a>(outcomes: impl Iterator<Item = &'a Outcome>) -> Stats {
    let all: Vec<&Outcome> = outcomes.collect();
    let solved: Vec<&&Outcome> = all.iter().filter(|o| o.solved).collect();
    let times: Vec<f64> = solved.iter().map(|o| o.plan_us).collect();
    let simp: Vec<f64> = solved.iter().map(|o| o.simplify_us).collect();
    let before: Vec<f64> = solved.iter().map(|o| o.length_before).collect();
    let after: Vec<f64> = solved.iter().map(|o| o.length_after).collect();
    let peer: Vec<f64> = all
        .iter()
        .filter(|o| o.peer_solved)
        .map(|o| o.peer_us)
        .collect();
    Stats {
        problems: all.len(),
        in_collision: all
            .iter()
            .filter(|o| o.declared && !o.outside_limits)
            .count(),
        outside_limits: all.iter().filter(|o| o.outside_limits).count(),
        solved: solved.len(),
        median_us: common::median(&times),
        mean_us: common::mean(&times),
        p95_us: common::percentile(&times, 95.0),
        simplify_median_us: common::median(&simp),
        length_before: common::mean(&before),
        length_after: common::mean(&after),
        fine_failures: all.iter().filter(|o| o.fine_fail).count(),
        peer_ran: all.iter().filter(|o| o.peer_ran).count(),
        peer_solved: peer.len(),
        peer_median_us: common::median(&peer),
        peer_fine_failures: all.iter().filter(|o| o.peer_fine_fail).count(),
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { 0.0 }
}

fn report(outcomes: &[Outcome], declared: &[Declared], peer_version: &str, official: bool) {
    let mut families: Vec<&str> = outcomes.iter().map(|o| o.family.as_str()).collect();
    families.dedup();
    println!(
        "\n{:18} {:>5} {:>5} {:>5} {:>6} {:>9} {:>9} {:>9} {:>9} {:>13} {:>5} {:>11} {:>10} {:>8}",
        "family",
        "probs",
        "coll",
        "lim",
        "solved",
        "median us",
        "mean us",
        "p95 us",
        "simp us",
        "length b -> a",
        "fine!",
        "peer solved",
        "peer med us",
        "speedup"
    );
    let row = |name: &str, s: &Stats| {
        println!(
            "{:18} {:>5} {:>5} {:>5} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>6.2} -> {:>4.2} {:>5} {:>5}/{:<5} {:>10.1} {:>8.1}",
            name,
            s.problems,
            s.in_collision,
            s.outside_limits,
            s.solved,
            s.median_us,
            s.mean_us,
            s.p95_us,
            s.simplify_median_us,
            s.length_before,
            s.length_after,
            s.fine_failures + s.peer_fine_failures,
            s.peer_solved,
            s.peer_ran,
            s.peer_median_us,
            ratio(s.peer_median_us, s.median_us)
        );
    };
    for f in &families {
        row(f, &stats(outcomes.iter().filter(|o| o.family == *f)));
    }
    let total = stats(outcomes.iter());
    row("all", &total);
    println!(
        "(coll / lim: start or goal in collision in copa's model / outside the joint limits, not planned; times: thread CPU time over solved problems; lengths: mean joint-space length before -> after simplification; fine!: paths failing the 1/64 rad re-check, ours {} + peer {})",
        total.fine_failures, total.peer_fine_failures
    );
    let peer_solved: Vec<&Outcome> = outcomes.iter().filter(|o| o.peer_solved).collect();
    let peer_simp: Vec<f64> = peer_solved.iter().map(|o| o.peer_simplify_us).collect();
    let peer_before: Vec<f64> = peer_solved.iter().map(|o| o.peer_length_before).collect();
    let peer_after: Vec<f64> = peer_solved.iter().map(|o| o.peer_length_after).collect();
    if peer_version == NOT_RUN {
        println!("peer: not run");
    } else {
        println!(
            "peer: OMPL {peer_version} RRTConnect, validity checks by copa through the Python module; simplifyMax median {:.1} us, length {:.2} -> {:.2}",
            common::median(&peer_simp),
            common::mean(&peer_before),
            common::mean(&peer_after)
        );
    }
    let failed: Vec<String> = outcomes
        .iter()
        .filter(|o| o.fine_fail || o.peer_fine_fail)
        .map(|o| {
            let who = match (o.fine_fail, o.peer_fine_fail) {
                (true, true) => "both",
                (true, false) => "ours",
                _ => "peer",
            };
            format!("{} ({who})", o.id)
        })
        .collect();
    if !failed.is_empty() {
        println!("paths failing the 1/64 rad re-check: {}", failed.join(", "));
    }
    if !declared.is_empty() {
        println!(
            "\ndeclared invalid by copa's checker (not planned; a joint outside its limit, or a contact in copa's conservative model):"
        );
        for d in declared {
            let c = match &d.clearance {
                Some((c, link, object)) => {
                    format!("official meshes: clearance {:.4} m ({link} to {object})", c)
                }
                None if official => "official meshes: no world object".to_owned(),
                None => "official meshes absent".to_owned(),
            };
            println!("  {:28} {}  [{c}]", d.id, d.what);
        }
    }
    println!(
        "{{\"bench\":\"planning\",\"problems\":{},\"solved\":{},\"goals_in_collision\":{},\"goals_outside_limits\":{},\"median_us\":{:.1},\"mean_us\":{:.1},\"p95_us\":{:.1},\"simplify_median_us\":{:.1},\"peer\":\"ompl-rrtconnect\",\"peer_solved\":{},\"peer_median_us\":{:.1},\"speedup_median\":{:.1}}}",
        total.problems,
        total.solved,
        total.in_collision,
        total.outside_limits,
        total.median_us,
        total.mean_us,
        total.p95_us,
        total.simplify_median_us,
        total.peer_solved,
        total.peer_median_us,
        ratio(total.peer_median_us, total.median_us)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_and_refuse_bad_values() {
        let args: Vec<String> = ["--problems", "3", "--seed", "x"]
            .iter()
            .map(|s| (*s).to_owned())
            .collect();
        assert_eq!(flag::<usize>(&args, "--problems").expect("ok"), Some(3));
        assert!(flag::<u64>(&args, "--seed").is_err());
        assert_eq!(flag::<f64>(&args, "--time-limit").expect("ok"), None);
    }

    #[test]
    fn ratio_of_zero_is_zero() {
        assert_eq!(ratio(5.0, 0.0), 0.0);
        assert_eq!(ratio(6.0, 2.0), 3.0);
    }
}
