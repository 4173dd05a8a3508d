//! Any bytes as an STL mesh, fitted with spheres: never a panic, and every vertex of the mesh
//! inside a fitted sphere (the fit's promise), on one thread and on three alike.
#![no_main]

use copa_robot::fit::{FitSettings, fit_mesh};
use copa_robot::mesh::TriMesh;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = TriMesh::from_stl_bytes(data) else {
        return;
    };
    let (lo, hi) = mesh.bounds();
    let size = (hi - lo).max();
    // A tolerance that follows the mesh's size keeps every input quick to fit.
    if !(size.is_finite() && size > 1e-6 && size < 1e6) {
        return;
    }
    let fit = |threads| {
        let settings = FitSettings {
            tolerance: size / 8.0,
            coarse_tolerance: size / 4.0,
            excess_spacing: size / 16.0,
            excess_samples: 32,
            threads,
            ..FitSettings::default()
        };
        fit_mesh(&mesh, &settings)
    };
    let Ok(one) = fit(1) else {
        return;
    };
    for v in &mesh.vertices {
        assert!(
            one.spheres.iter().any(|s| (v - s.center).norm() <= s.radius * (1.0 + 1e-9) + 1e-12),
            "vertex {v} outside every sphere"
        );
    }
    let three = fit(3).expect("the same settings");
    assert_eq!(one, three);
});
