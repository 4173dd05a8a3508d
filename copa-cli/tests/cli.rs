//! The `copa` binary on the shipped example capture and on bad input.

mod common;
use common::copa;

fn angle_deg(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    (dot / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

fn vec3(v: &serde_json::Value) -> Vec<f64> {
    // nalgebra serialises a unit vector as [[x, y, z]] and a point as [x, y, z].
    let v = if v[0].is_array() { &v[0] } else { v };
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

#[test]
fn model_parts_on_the_example_matches_the_rendered_geometry() {
    let out = copa(&[
        "model-parts",
        "--capture",
        "fixtures/captures/tabletop",
        "--masks",
        "fixtures/captures/tabletop/masks",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let table = &report["table"];
    assert!(vec3(&table["point"])[2].abs() < 0.002, "table {table}");
    assert!(angle_deg(&vec3(&table["normal"]), &[0.0, 0.0, 1.0]) < 1.0);
    let parts = report["parts"].as_array().expect("parts");
    let names: Vec<&str> = parts
        .iter()
        .map(|p| p["name"].as_str().expect("name"))
        .collect();
    assert_eq!(
        names,
        ["block", "book", "hammer_handle", "hammer_head", "nail"]
    );
    let part = |name: &str| &parts[names.iter().position(|n| *n == name).expect("part")]["element"];

    // Ground truth from the example's generator: the handle runs along yaw 0.5 rad, away from the base.
    let handle = part("hammer_handle");
    assert_eq!(handle["kind"], "vector");
    let axis = [0.5f64.cos(), 0.5f64.sin(), 0.0];
    assert!(
        angle_deg(&vec3(&handle["direction"]), &axis) < 2.0,
        "{handle}"
    );
    // The nail stands up; its tail is the lower (nearer) end.
    let nail = part("nail");
    assert_eq!(nail["kind"], "vector");
    assert!(
        angle_deg(&vec3(&nail["direction"]), &[0.0, 0.0, 1.0]) < 3.0,
        "{nail}"
    );
    for flat in ["book", "block"] {
        let e = part(flat);
        assert_eq!(e["kind"], "surface", "{flat}");
        assert!(
            angle_deg(&vec3(&e["normal"]), &[0.0, 0.0, 1.0]) < 2.0,
            "{flat}: {e}"
        );
    }
    assert!((vec3(&part("book")["centre"])[2] - 0.03).abs() < 0.003);

    // The table output is readable too.
    let text = copa(&[
        "model-parts",
        "--capture",
        "fixtures/captures/tabletop",
        "--masks",
        "fixtures/captures/tabletop/masks",
    ]);
    assert!(text.status.success());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("hammer_handle  vector"), "{text}");
}

#[test]
fn bad_input_is_exit_code_2_with_the_file_named() {
    let out = copa(&[
        "model-parts",
        "--capture",
        "no/such/capture",
        "--masks",
        "fixtures/captures/tabletop/masks",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no/such/capture/camera.json"), "{err}");

    let out = copa(&["model-parts", "--capture", "fixtures/captures/tabletop"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no part masks"));

    let out = copa(&[
        "model-parts",
        "--capture",
        "fixtures/captures/tabletop",
        "--masks",
        "fixtures/captures/tabletop/masks",
        "--aspect-threshold",
        "0.5",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("aspect_threshold"));

    // A mask with no pixels: the error names the mask and the count.
    let dir = std::env::temp_dir().join(format!("copa-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let empty = dir.join("empty_part.png");
    image::GrayImage::new(640, 480)
        .save(&empty)
        .expect("write mask");
    let small = dir.join("small.png");
    image::GrayImage::new(64, 48)
        .save(&small)
        .expect("write mask");
    let out = copa(&[
        "model-parts",
        "--capture",
        "fixtures/captures/tabletop",
        "--mask",
        empty.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("empty_part") && err.contains("got 0"), "{err}");
    let out = copa(&[
        "model-parts",
        "--capture",
        "fixtures/captures/tabletop",
        "--mask",
        small.to_str().expect("utf-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("small.png") && err.contains("64x48"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
