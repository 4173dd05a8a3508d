//! `copa run` end to end on the shipped example with its recorded transcript, and on bad input.

use std::path::PathBuf;

mod common;
use common::copa;

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

const EXAMPLE: [&str; 7] = [
    "run",
    "--capture",
    "fixtures/captures/tabletop",
    "--instruction",
    "hammer the nail into the block",
    "--vlm",
    "replay:fixtures/vlm/tabletop_pipeline.jsonl",
];

#[test]
fn the_readme_example_writes_a_checked_plan() {
    let out = out_dir("run-example");
    let o = copa(&[&EXAMPLE[..], &["--out", out.to_str().expect("utf-8")]].concat());
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("pre-grasp -> grasp -> lift -> P1 -> P2"),
        "{stdout}"
    );
    assert!(
        stdout.contains("Point 1 is 13 cm above the table surface."),
        "{stdout}"
    );

    // plan.json: the grasp, five poses, six exchanges and a trajectory through every pose.
    let plan = copa_capture::Plan::read(&out.join("plan.json")).expect("plan.json reads");
    assert_eq!(plan.poses.len(), 5);
    assert_eq!(plan.vlm_exchanges.len(), 6);
    let traj = plan.trajectory.expect("a trajectory");
    assert_eq!(traj.joint_names.len(), 7);
    assert!(traj.points.len() > 10);
    assert!(traj.points.windows(2).all(|w| w[1].time_s > w[0].time_s));
    // The last trajectory point puts the hand on the last pose.
    let last = traj.points.last().expect("points");
    let hand = last.hand_position.expect("hand position");
    let p2 = plan.poses[4].pose.translation;
    let d: f64 = hand
        .iter()
        .zip(p2)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(d < 1e-3, "hand ends {d} m from P2");
    // Every image the plan names exists.
    for im in &plan.images {
        assert!(out.join(&im.path).is_file(), "{} missing", im.path);
    }
    // The MCAP opens and holds the plan's scene.
    let info = copa(&[
        "capture",
        "info",
        out.join("plan.mcap").to_str().expect("utf-8"),
    ]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    // The MCAP draws the arm at every trajectory point, from the scene's time on, reaching P2.
    let bytes = std::fs::read(out.join("plan.mcap")).expect("plan.mcap");
    let mut scene_stamp = None;
    let mut arm = Vec::new();
    let mut joints = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
        match m.channel.topic.as_str() {
            "/plan/scene" => scene_stamp = Some(m.log_time),
            "/plan/arm" => arm.push((m.log_time, v)),
            "/plan/joints" => joints.push(v),
            _ => {}
        }
    }
    let t0 = scene_stamp.expect("the plan's scene");
    assert_eq!(arm.len(), traj.points.len());
    assert_eq!(joints.len(), traj.points.len());
    for ((stamp, _), p) in arm.iter().zip(&traj.points) {
        assert_eq!(*stamp, t0 + (p.time_s * 1e9).round() as u64);
    }
    let nearest = arm.last().expect("arm").1["entities"][0]["spheres"]
        .as_array()
        .expect("spheres")
        .iter()
        .map(|s| {
            let c = &s["pose"]["position"];
            ["x", "y", "z"]
                .iter()
                .zip(hand)
                .map(|(k, h)| (c[k].as_f64().expect("coordinate") - h).powi(2))
                .sum::<f64>()
                .sqrt()
                - s["size"]["x"].as_f64().expect("diameter") / 2.0
        })
        .fold(f64::INFINITY, f64::min);
    // The hand's point lies between the fingertips, at most a finger's width from its spheres.
    assert!(
        nearest < 0.03,
        "the arm's last spheres are {nearest} m from the hand"
    );
    let q: Vec<f64> = serde_json::from_value(joints.last().expect("joints")["position"].clone())
        .expect("positions");
    assert_eq!(q, last.positions);
    // The transcript of this run replays itself.
    assert!(out.join("transcript.jsonl").is_file());
}

#[test]
fn json_summary_names_the_grasp_and_times() {
    let out = out_dir("run-json");
    let o = copa(
        &[
            &EXAMPLE[..],
            &[
                "--out",
                out.to_str().expect("utf-8"),
                "--json",
                "--no-motion",
            ],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON summary");
    assert_eq!(v["poses"].as_array().map(Vec::len), Some(5));
    assert!(v["solve_loss"].as_f64().is_some_and(|l| l < 1e-3));
    assert!(v["plan_ms"].is_null(), "--no-motion plans nothing");
}

#[test]
fn a_missing_capture_is_bad_input() {
    let out = out_dir("run-missing");
    let o = copa(&[
        "run",
        "--capture",
        "fixtures/captures/nope",
        "--instruction",
        "x",
        "--vlm",
        "replay:fixtures/vlm/tabletop_pipeline.jsonl",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("fixtures/captures/nope"), "{err}");
}

#[test]
fn a_replay_without_the_question_fails_naming_the_stage() {
    let out = out_dir("run-other-instruction");
    let o = copa(&[
        "run",
        "--capture",
        "fixtures/captures/tabletop",
        "--instruction",
        "put the book on the block",
        "--vlm",
        "replay:fixtures/vlm/tabletop_pipeline.jsonl",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("grasp-object"), "{err}");
    // What the stage drew is kept for a look.
    assert!(out.join("images/grasp_objects.png").is_file());
}

#[test]
fn verbose_runs_say_each_question_to_the_model_and_the_stages() {
    let out = out_dir("run-verbose");
    let o = copa(&[&EXAMPLE[..], &["--out", out.to_str().expect("utf-8"), "-v"]].concat());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    for want in [
        "model: question 1 (grasp_object) ... answered in",
        "model: question 6 (constraints) ... answered in",
        "grasp: object 2",
        "motion: 5 poses reached",
    ] {
        assert!(stderr.contains(want), "'{want}' missing from:\n{stderr}");
    }
    // Without -v and without a terminal, stderr stays quiet.
    let quiet = copa(&[&EXAMPLE[..], &["--out", out.to_str().expect("utf-8")]].concat());
    assert!(quiet.status.success());
    assert!(!String::from_utf8_lossy(&quiet.stderr).contains("model: question"));
}
