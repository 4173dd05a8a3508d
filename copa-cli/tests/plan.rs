//! `copa plan` on small MoveIt scenes written by the tests, and on bad input.

use std::path::PathBuf;
use std::process::Command;

fn copa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(args)
        .output()
        .expect("copa runs")
}

/// `copa plan --scene SCENE --request REQUEST` with `extra` arguments after them.
fn plan(scene: &str, request: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["plan", "--scene", scene, "--request", request];
    args.extend_from_slice(extra);
    copa(&args)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn write(name: &str, body: &str) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("copa-plan-cli");
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let p = dir.join(name);
    std::fs::write(&p, body).expect("write");
    p.display().to_string()
}

const WALL_SCENE: &str = r#"
world:
  collision_objects:
    - id: wall
      primitives: [{type: box, dimensions: [0.04, 0.24, 0.8]}]
      primitive_poses: [{position: [0.45, 0, 0.4], orientation: [0, 0, 0, 1]}]
    - id: table
      primitives: [{type: box, dimensions: [1.2, 1.6, 0.1]}]
      primitive_poses: [{position: [0.5, 0, -0.06], orientation: [0, 0, 0, 1]}]
"#;

fn request(start: [f64; 7], goal: [f64; 7]) -> String {
    let names: Vec<String> = (1..=7).map(|i| format!("panda_joint{i}")).collect();
    let mut s = format!(
        "start_state:\n  joint_state:\n    name: [{}]\n    position: [{}]\ngoal_constraints:\n  - joint_constraints:\n",
        names.join(", "),
        start.map(|v| v.to_string()).join(", ")
    );
    for (n, v) in names.iter().zip(goal) {
        s.push_str(&format!("      - {{joint_name: {n}, position: {v}}}\n"));
    }
    s
}

const START: [f64; 7] = [-0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
const GOAL: [f64; 7] = [0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];

#[test]
fn plans_around_a_wall() {
    let scene = write("wall_scene.yaml", WALL_SCENE);
    let req = write("wall_request.yaml", &request(START, GOAL));
    let out = plan(&scene, &req, &["--seed", "4"]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}\n{stdout}", text(&out.stderr));
    for want in [
        "status       solved",
        "iterations",
        "nodes",
        "waypoints",
        "trajectory",
    ] {
        assert!(stdout.contains(want), "missing {want:?} in\n{stdout}");
    }
    let json_out = write("plan_out.json", "");
    let out = plan(&scene, &req, &["--seed", "4", "--json", "--out", &json_out]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["plan"]["report"]["status"], "solved");
    let times = v["plan"]["trajectory"]["times"].as_array().expect("times");
    assert!(times.len() > 10);
    let first = &v["plan"]["trajectory"]["positions"][0];
    assert_eq!(first[0].as_f64(), Some(-0.9));
    let file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_out).expect("out file")).expect("json");
    assert_eq!(file, v);
    // Same seed, same plan.
    let again = plan(&scene, &req, &["--seed", "4", "--json"]);
    let w: serde_json::Value = serde_json::from_slice(&again.stdout).expect("json");
    assert_eq!(v["plan"]["path"], w["plan"]["path"]);
}

#[test]
fn start_in_collision_exits_3_and_names_the_contact() {
    let scene = write("wall_scene2.yaml", WALL_SCENE);
    let req = write(
        "collide_request.yaml",
        &request([0.0, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785], GOAL),
    );
    let out = plan(&scene, &req, &[]);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("start in collision"), "{stdout}");
    assert!(stdout.contains("wall"), "{stdout}");
    assert!(text(&out.stderr).contains("no plan"));
}

#[test]
fn bad_input_exits_2_with_file_and_line() {
    let scene = write("broken_scene.yaml", "world:\n  collision_objects: [\n");
    let req = write("ok_request.yaml", &request(START, GOAL));
    let out = plan(&scene, &req, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("broken_scene.yaml:"), "{err}");

    let good = write("wall_scene3.yaml", WALL_SCENE);
    let short =
        request(START, GOAL).replace("      - {joint_name: panda_joint7, position: 0.785}\n", "");
    assert_ne!(short, request(START, GOAL));
    let req = write("short_request.yaml", &short);
    let out = plan(&good, &req, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("panda_joint7") || err.contains("names"),
        "{err}"
    );

    let out = plan("no/such.yaml", &req, &[]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("no/such.yaml"), "{err}");
    // The operating system's reason once, though both the error and its source say it.
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

/// The messages of an MCAP file, topic by topic: `(log time, JSON)`.
fn mcap_messages(path: &str) -> std::collections::BTreeMap<String, Vec<(u64, serde_json::Value)>> {
    let bytes = std::fs::read(path).expect("mcap file");
    let mut out = std::collections::BTreeMap::<String, Vec<_>>::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        let v = serde_json::from_slice(&m.data).expect("json message");
        out.entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    out
}

/// The spheres of every entity of a `foxglove.SceneUpdate`, and how many are red.
fn spheres(update: &serde_json::Value) -> (usize, usize) {
    let mut all = 0;
    let mut red = 0;
    for e in update["entities"].as_array().expect("entities") {
        for s in e["spheres"].as_array().expect("spheres") {
            all += 1;
            if s["color"]["r"] == 1.0 && s["color"]["g"].as_f64() < Some(0.2) {
                red += 1;
            }
        }
    }
    (all, red)
}

#[test]
fn mcap_output_draws_the_scene_the_arm_and_the_motion() {
    let scene = write("wall_scene_mcap.yaml", WALL_SCENE);
    let req = write("wall_request_mcap.yaml", &request(START, GOAL));
    let file = write("wall_plan.mcap", "");
    let out = plan(&scene, &req, &["--seed", "4", "--json", "--mcap", &file]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let traj = &v["plan"]["trajectory"];
    let times = traj["times"].as_array().expect("times");
    let m = mcap_messages(&file);
    let topics: Vec<&str> = m.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            "/plan/arm",
            "/plan/goals",
            "/plan/hand_path",
            "/plan/joints",
            "/plan/start",
            "/plan/world"
        ]
    );
    // The world: the scene's boxes where the scene puts them.
    let world = &m["/plan/world"][0].1["entities"];
    let wall = world
        .as_array()
        .expect("entities")
        .iter()
        .find(|e| e["id"] == "wall")
        .expect("the wall");
    let cube = &wall["cubes"][0];
    for (k, want) in [("x", 0.04), ("y", 0.24), ("z", 0.8)] {
        assert!((cube["size"][k].as_f64().expect("size") - want).abs() < 1e-9);
    }
    assert!((cube["pose"]["position"]["x"].as_f64().expect("x") - 0.45).abs() < 1e-9);
    // The arm at every sample, stamped with the sample's time; the joints end at the goal.
    for topic in ["/plan/arm", "/plan/joints"] {
        assert_eq!(m[topic].len(), times.len(), "{topic}");
        for ((stamp, _), t) in m[topic].iter().zip(times) {
            let t = t.as_f64().expect("time");
            assert_eq!(*stamp, (t * 1e9).round() as u64, "{topic}");
        }
    }
    let (arm, red) = spheres(&m["/plan/arm"][0].1);
    assert!(arm > 30, "{arm} coarse spheres");
    assert_eq!(red, 0);
    let last = &m["/plan/joints"].last().expect("joints").1;
    for (x, g) in last["position"]
        .as_array()
        .expect("position")
        .iter()
        .zip(GOAL)
    {
        assert!((x.as_f64().expect("joint") - g).abs() < 1e-9);
    }
    assert_eq!(last["name"][0], "panda_joint1");
    let path = &m["/plan/hand_path"][0].1["entities"][0]["lines"][0]["points"];
    assert_eq!(path.as_array().expect("points").len(), times.len());
    // The start and the goal with the fine spheres, more than the coarse ones, none red.
    for topic in ["/plan/start", "/plan/goals"] {
        let (n, red) = spheres(&m[topic][0].1);
        assert!(n > 10 * arm, "{topic}: {n} spheres");
        assert_eq!(red, 0, "{topic}");
    }
}

#[test]
fn mcap_output_of_a_goal_in_collision_shows_the_links_in_contact() {
    let scene = write("wall_scene_mcap2.yaml", WALL_SCENE);
    let hit = [0.0, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
    let req = write("wall_goal_hit.yaml", &request(START, hit));
    let file = write("wall_goal_hit.mcap", "");
    let out = plan(&scene, &req, &["--mcap", &file]);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let m = mcap_messages(&file);
    assert!(!m.contains_key("/plan/arm"), "no motion without a plan");
    let (n, red) = spheres(&m["/plan/goals"][0].1);
    assert!(red > 0 && red < n, "{red} of {n} goal spheres red");
    assert_eq!(spheres(&m["/plan/start"][0].1).1, 0);

    // An unusable path stops the command before it plans.
    let out = plan(&scene, &req, &["--mcap", "no/such/dir/plan.mcap"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("no/such/dir/plan.mcap"), "{err}");
    assert!(text(&out.stdout).is_empty());
}

/// Slabs beside the fingertips at the ready pose: clear of fingers open at their 0.04 m limit,
/// in the way of fingers at the 0.065 m MotionBenchMaker's requests give.
const SLAB_SCENE: &str = r#"
world:
  collision_objects:
    - id: left_slab
      primitives: [{type: box, dimensions: [0.1, 0.01, 0.02]}]
      primitive_poses: [{position: [0.307, 0.08, 0.48], orientation: [0, 0, 0, 1]}]
    - id: right_slab
      primitives: [{type: box, dimensions: [0.1, 0.01, 0.02]}]
      primitive_poses: [{position: [0.307, -0.08, 0.48], orientation: [0, 0, 0, 1]}]
"#;

#[test]
fn fingers_beyond_their_limit_are_clamped_with_a_note_unless_kept_as_given() {
    const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let scene = write("slab_scene.yaml", SLAB_SCENE);
    let body = request(READY, [-1.2, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]).replace(
        "    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]\n    position: [",
        "    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1, panda_finger_joint2]\n    position: [",
    );
    let body = body.replacen(
        "]\ngoal_constraints",
        ", 0.065, 0.065]\ngoal_constraints",
        1,
    );
    assert!(body.contains("0.065, 0.065]"), "{body}");
    let req = write("wide_fingers_request.yaml", &body);

    let out = plan(&scene, &req, &[]);
    let stderr = text(&out.stderr);
    assert!(out.status.success(), "{stderr}\n{}", text(&out.stdout));
    assert!(
        stderr.contains("wide_fingers_request.yaml")
            && stderr.contains("panda_finger_joint1 to 0.065 m")
            && stderr.contains("planning with 0.04 m")
            && stderr.contains("--fingers-as-given"),
        "{stderr}"
    );

    let out = plan(&scene, &req, &["--fingers-as-given"]);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("start in collision"), "{stdout}");
    assert!(
        stdout.contains("finger") && stdout.contains("slab"),
        "{stdout}"
    );
    assert!(
        !text(&out.stderr).contains("note:"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_goal_just_past_a_limit_names_the_distance_and_the_tolerance_that_moves_it() {
    const TABLE_SCENE: &str = r#"
world:
  collision_objects:
    - id: table
      primitives: [{type: box, dimensions: [1.2, 1.6, 0.1]}]
      primitive_poses: [{position: [0.5, 0, -0.06], orientation: [0, 0, 0, 1]}]
"#;
    // Joint 4's upper limit is -0.0698: this goal is 0.0006 rad beyond it.
    let scene = write("table_scene.yaml", TABLE_SCENE);
    let goal = [0.9, 0.0, 0.0, -0.0692, 0.0, 1.0, 0.785];
    let req = write("past_limit_request.yaml", &request(START, goal));
    let out = plan(&scene, &req, &[]);
    assert_eq!(out.status.code(), Some(3), "{}", text(&out.stderr));
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert!(
        stdout.contains("panda_joint4 = -0.0692 outside") && stdout.contains("0.0006 beyond"),
        "{stdout}"
    );
    assert!(
        stderr.contains("--goal-limit-tolerance 0.0006 "),
        "{stderr}"
    );

    // The tolerance the note names is enough: the trajectory ends on the limit.
    let out = plan(
        &scene,
        &req,
        &["--goal-limit-tolerance", "0.0006", "--json"],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let positions = v["plan"]["trajectory"]["positions"]
        .as_array()
        .expect("positions");
    let last = positions.last().expect("a sample");
    assert_eq!(last[3].as_f64(), Some(-0.0698), "{last}");
    assert!(
        !text(&out.stderr).contains("--goal-limit-tolerance"),
        "{}",
        text(&out.stderr)
    );
}

/// The example arm's files in `fixtures/robots/arm3`.
fn arm3(file: &str) -> String {
    format!(
        "{}/../fixtures/robots/arm3/{file}",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn plans_for_a_urdf_arm_with_its_collision_spheres() {
    let (urdf, spheres) = (arm3("arm3.urdf"), arm3("collision_spheres.json"));
    let (scene, req) = (arm3("post_scene.yaml"), arm3("request.yaml"));
    let arm = [
        "--urdf",
        &urdf,
        "--spheres",
        &spheres,
        "--tip",
        "tool",
        "--json",
    ];
    let run = |extra: &[&str]| {
        let out = plan(&scene, &req, &[&arm[..], extra].concat());
        assert!(out.status.success(), "{}", text(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("json")
    };
    let v = run(&[]);
    assert_eq!(v["joints"], serde_json::json!(["j1", "j2", "j3"]));
    // Turning the first joint alone sweeps the last link through the post: the path goes
    // around it.
    let path = v["plan"]["path"].as_array().expect("path");
    assert!(path.len() >= 3, "{path:?}");
    let last = v["plan"]["trajectory"]["positions"]
        .as_array()
        .and_then(|p| p.last())
        .expect("positions");
    assert_eq!(last, &serde_json::json!([1.2, 0.9, 0.6]));
    // Lower acceleration limits make the same path slower.
    let duration = |v: &serde_json::Value| {
        v["plan"]["trajectory"]["times"]
            .as_array()
            .and_then(|t| t.last())
            .and_then(serde_json::Value::as_f64)
            .expect("times")
    };
    let slow = run(&["--acceleration-limits", "0.5"]);
    assert_eq!(slow["plan"]["path"], v["plan"]["path"]);
    assert!(
        duration(&slow) > duration(&v) + 0.5,
        "{} vs {}",
        duration(&slow),
        duration(&v)
    );

    assert!(!text(&plan(&scene, &req, &arm).stderr).contains("velocity"));
    // A joint without a velocity limit (URDF velocity 0) is timed by its acceleration alone, and
    // the command says so.
    let given = std::fs::read_to_string(&urdf).expect("the example arm");
    let free = given.replacen(r#"upper="3" velocity="2""#, r#"upper="3" velocity="0""#, 1);
    assert_ne!(free, given);
    let free = write("arm3_free_j1.urdf", &free);
    let out = plan(
        &scene,
        &req,
        &["--urdf", &free, "--spheres", &spheres, "--tip", "tool"],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let err = text(&out.stderr);
    assert!(
        err.contains("no velocity limit for j1 in the URDF"),
        "{err}"
    );

    // Bad robot input is named.
    let out = plan(
        &scene,
        &req,
        &[&arm[..], &["--acceleration-limits", "1,2"]].concat(),
    );
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(
        err.contains("--acceleration-limits") && err.contains("3 joints"),
        "{err}"
    );
    let out = plan(
        &scene,
        &req,
        &[
            "--urdf",
            &urdf,
            "--spheres",
            "no/such/spheres.json",
            "--tip",
            "tool",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("no/such/spheres.json"));
    let out = plan(
        &scene,
        &req,
        &["--urdf", &urdf, "--spheres", &spheres, "--tip", "nope"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("nope"), "{}", text(&out.stderr));
}
