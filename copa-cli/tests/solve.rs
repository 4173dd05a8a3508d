//! `copa solve` on the shipped task examples and on bad input.

use std::path::PathBuf;
use std::process::Output;

mod common;
use common::copa;

fn solve(task: &str, constraints_ext: &str, extra: &[&str]) -> Output {
    let el = format!("fixtures/constraints/{task}.elements.json");
    let c = format!("fixtures/constraints/{task}.constraints.{constraints_ext}");
    let mut args = vec!["solve", "--elements", &el, "--constraints", &c];
    args.extend_from_slice(extra);
    copa(&args)
}

fn write_temp(name: &str, text: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("copa-solve-tests");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

#[test]
fn every_task_example_solves_and_prints_poses() {
    for task in ["hammer", "pour", "spoon", "flower", "button", "drawer"] {
        let out = solve(task, "txt", &[]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{task}: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("converged after"), "{task}: {stdout}");
        assert!(stdout.contains("hand after"), "{task}");
        assert!(stdout.contains("residuals"), "{task}");
        assert!(stdout.contains("  P1  "), "{task}");
    }
}

#[test]
fn hammer_json_output_puts_the_head_above_the_nail() {
    for ext in ["txt", "json"] {
        let out = solve("hammer", ext, &["--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        assert_eq!(v["status"]["status"], "converged");
        assert!(v["loss"].as_f64().expect("loss") < 1e-6);
        let residuals = v["residuals"].as_array().expect("residuals");
        assert_eq!(residuals.len(), 3);
        assert_eq!(
            residuals[0]["constraint"],
            "Vector 2 and Vector 3 are on the same line, with the opposite direction."
        );
        // P1 then "Move down 6 cm."
        let poses = v["poses"].as_array().expect("poses");
        assert_eq!(poses.len(), 2);
        let z = |i: usize| {
            poses[i]["world_from_hand"]["translation"][2]
                .as_f64()
                .expect("z")
        };
        assert!((z(0) - z(1) - 0.06).abs() < 1e-9);
        // the head's tip (0.47, -0.17, 0.10) goes to 5 cm above the nail's tip (0.62, 0.12, 0.12)
        let t = &v["transform"];
        let q: Vec<f64> = t["rotation_xyzw"]
            .as_array()
            .expect("q")
            .iter()
            .map(|x| x.as_f64().expect("f"))
            .collect();
        let tr: Vec<f64> = t["translation"]
            .as_array()
            .expect("t")
            .iter()
            .map(|x| x.as_f64().expect("f"))
            .collect();
        let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q[3], q[0], q[1], q[2],
        ));
        let p = rot * nalgebra::Vector3::new(0.47, -0.17, 0.10)
            + nalgebra::Vector3::new(tr[0], tr[1], tr[2]);
        assert!(
            (p - nalgebra::Vector3::new(0.62, 0.12, 0.17)).norm() < 1e-5,
            "{p:?}"
        );
    }
}

#[test]
fn bad_input_exits_2_and_names_file_and_line() {
    let c = write_temp(
        "bad.txt",
        "prose\n<Start Constraint>\n1. Vector 2 is parallel to the table surface.\n2. Vector 9 is parallel to the table surface.\n<End Constraint>\n",
    );
    let out = copa(&[
        "solve",
        "--elements",
        "fixtures/constraints/hammer.elements.json",
        "--constraints",
        &c.to_string_lossy(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt") && err.contains("line 4") && err.contains("Vector 9"),
        "{err}"
    );

    let c = write_temp(
        "unknown.txt",
        "<Start Constraint>\nVector 2 dances.\n<End Constraint>\n",
    );
    let out = copa(&[
        "solve",
        "--elements",
        "fixtures/constraints/hammer.elements.json",
        "--constraints",
        &c.to_string_lossy(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 2"));

    let e = write_temp(
        "nan.elements.json",
        r#"{"elements": [{"id": "1", "kind": "point", "point": [0, 0, 1e999]}]}"#,
    );
    let out = copa(&[
        "solve",
        "--elements",
        &e.to_string_lossy(),
        "--constraints",
        "fixtures/constraints/hammer.constraints.txt",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("nan.elements.json"));

    let out = copa(&[
        "solve",
        "--elements",
        "fixtures/constraints/missing.json",
        "--constraints",
        "fixtures/constraints/hammer.constraints.txt",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn contradictory_constraints_exit_3_but_still_report() {
    let c = write_temp(
        "contradiction.txt",
        "<Start Constraint>\nPoint 2 is 10 cm above the table surface.\nPoint 2 is 20 cm above the table surface.\n<End Constraint>\n",
    );
    let out = copa(&[
        "solve",
        "--elements",
        "fixtures/constraints/hammer.elements.json",
        "--constraints",
        &c.to_string_lossy(),
    ]);
    assert_eq!(out.status.code(), Some(3));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("infeasible"), "{stdout}");
    assert!(
        stdout.contains("Point 2 is 20 cm above the table surface."),
        "{stdout}"
    );
}
