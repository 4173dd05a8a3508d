//! `copa robot ...` on the shipped Panda and on small descriptions written by the tests.

use std::path::PathBuf;

mod common;
use common::{copa, root};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

#[test]
fn fit_collision_contains_a_box_and_keeps_urdf_spheres() {
    let dir = scratch("fit_box");
    let urdf = dir.join("block.urdf");
    std::fs::write(
        &urdf,
        r#"<robot name="block">
  <link name="base">
    <collision><origin xyz="0.1 0 0" rpy="0 0 0.3"/><geometry><box size="0.06 0.04 0.1"/></geometry></collision>
    <collision><origin xyz="0 0 0.2"/><geometry><sphere radius="0.03"/></geometry></collision>
  </link>
</robot>"#,
    )
    .expect("write urdf");
    let out_file = dir.join("spheres.json");
    let out = copa(&[
        "robot",
        "fit-collision",
        urdf.to_str().expect("utf-8 path"),
        "--out",
        out_file.to_str().expect("utf-8 path"),
        "--tolerance",
        "0.004",
    ]);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("worst excess"), "{stdout}");
    let spheres: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).expect("read")).expect("JSON");
    assert_eq!(spheres["format"], "copa-collision-spheres/1");
    let link = &spheres["links"][0];
    assert_eq!(link["link"], "base");
    assert!(link["worst_excess"].as_f64().expect("excess") <= 0.004 + 1e-5);
    let fine: Vec<Vec<f64>> = link["spheres"]
        .as_array()
        .expect("spheres")
        .iter()
        .map(numbers)
        .collect();
    // The URDF's own sphere is kept as it is.
    assert!(
        fine.iter()
            .any(|s| s[2] == 0.2 && (s[3] - 0.03).abs() < 1e-5)
    );
    // Every corner of the turned box is inside a sphere.
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    for k in 0..8 {
        let x = if k & 1 == 0 { -0.03 } else { 0.03 };
        let y = if k & 2 == 0 { -0.02 } else { 0.02 };
        let z = if k & 4 == 0 { -0.05 } else { 0.05 };
        let p = [0.1 + c * x - s * y, s * x + c * y, z];
        assert!(
            fine.iter().any(|sp| {
                let d: f64 = (0..3).map(|i| (p[i] - sp[i]).powi(2)).sum::<f64>().sqrt();
                d <= sp[3]
            }),
            "corner {p:?} outside"
        );
    }
}

#[test]
fn refitting_the_example_arm_writes_its_shipped_spheres_and_a_row_per_link() {
    let out_file = scratch("fit_arm3").join("spheres.json");
    let out = copa(&[
        "robot",
        "fit-collision",
        "fixtures/robots/arm3/arm3.urdf",
        "--out",
        out_file.to_str().expect("utf-8 path"),
    ]);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The fit is deterministic, whatever the number of cores.
    let written = std::fs::read_to_string(&out_file).expect("read");
    let shipped =
        std::fs::read_to_string(root().join("fixtures/robots/arm3/collision_spheres.json"))
            .expect("shipped");
    assert!(
        written == shipped,
        "the refit differs from the shipped spheres"
    );
    // The header, one row per link in the file's order, then the total.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(lines[0].starts_with("robot arm3"), "{stdout}");
    let links: Vec<&str> = lines[1..lines.len() - 1]
        .iter()
        .map(|l| l.split_whitespace().next().unwrap_or(""))
        .collect();
    assert_eq!(links, ["base", "l1", "l2", "l3"], "{stdout}");
    assert!(
        lines[lines.len() - 1].starts_with("total 577 fine spheres"),
        "{stdout}"
    );
}

#[test]
fn fk_then_ik_round_trip_on_the_panda() {
    let ready = "0,-0.785,0,-2.356,0,1.571,0.785";
    let fk = json(&copa(&[
        "robot",
        "fk",
        "fixtures/robots/panda/panda.urdf",
        "--tip",
        "panda_hand_tcp",
        "--q",
        ready,
    ]));
    let p = numbers(&fk["pose"]["position"]);
    let quat = numbers(&fk["pose"]["quaternion_xyzw"]);
    // The ready pose puts the TCP about 0.31 m in front of the base, 0.49 m up, pointing down.
    assert!(
        (p[0] - 0.307).abs() < 0.01 && p[1].abs() < 1e-3 && (p[2] - 0.487).abs() < 0.01,
        "{p:?}"
    );
    let join = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.12}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    let ik = json(&copa(&[
        "robot",
        "ik",
        "fixtures/robots/panda/panda.urdf",
        "--tip",
        "panda_hand_tcp",
        "--position",
        &join(&p),
        "--quaternion",
        &join(&quat),
    ]));
    assert_eq!(ik["converged"], true);
    assert!(ik["position_error"].as_f64().expect("error") <= 1e-5);
    let q = numbers(&ik["q"]);
    let again = json(&copa(&[
        "robot",
        "fk",
        "fixtures/robots/panda/panda.urdf",
        "--tip",
        "panda_hand_tcp",
        "--q",
        &join(&q),
    ]));
    let p2 = numbers(&again["pose"]["position"]);
    for i in 0..3 {
        assert!((p[i] - p2[i]).abs() < 2e-5);
    }
}

#[test]
fn bad_input_and_infeasible_targets_have_their_exit_codes() {
    let out = copa(&["robot", "fk", "no/such.urdf", "--tip", "x", "--q", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such.urdf"));

    let dir = scratch("bad_urdf");
    let broken = dir.join("broken.urdf");
    std::fs::write(&broken, "<robot name=\"r\">\n<link name=\"a\">\n</robot>\n").expect("write");
    let out = copa(&[
        "robot",
        "fit-collision",
        broken.to_str().expect("utf-8"),
        "--out",
        "x.json",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("broken.urdf:3:"), "{err}");

    let out = copa(&[
        "robot",
        "fk",
        "fixtures/robots/panda/panda.urdf",
        "--tip",
        "panda_hand_tcp",
        "--q",
        "0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected 7 joint values, got 3"));

    let out = copa(&[
        "robot",
        "ik",
        "fixtures/robots/panda/panda.urdf",
        "--tip",
        "panda_hand_tcp",
        "--position",
        "3,0,0",
        "--quaternion",
        "0,0,0,1",
        "--tries",
        "5",
    ]);
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("IK failed after 5 tries"));
}
