//! Any bytes as a MoveIt planning scene or motion plan request: an error or a value, never a
//! panic; a parsed scene also builds a collision world.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(scene) = copa_plan::Scene::from_yaml_str(text, "scene.yaml") {
            let _ = copa_plan::World::from_scene(&scene);
        }
        if let Ok(request) = copa_plan::Request::from_yaml_str(text, "request.yaml") {
            let _ = request.start.len() + request.goals.len();
        }
    }
});
