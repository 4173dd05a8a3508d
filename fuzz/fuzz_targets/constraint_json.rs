//! Any text as the JSON constraint form and as an elements file (the input split at its first
//! U+0001: constraints before, elements after): an error or a value, never a panic; when both
//! parse, binding and solving never panic either.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let (constraints, elements) = text.split_once('\u{1}').unwrap_or((text, text));
    let set = copa_constraints::parse_json(constraints);
    let elements = copa_constraints::Elements::from_json(elements);
    if let Ok(set) = &set {
        let _ = copa_constraints::to_json(set);
    }
    if let (Ok(set), Ok(elements)) = (set, elements) {
        if let Ok(p) = copa_constraints::Problem::new(&set, &elements) {
            let s = copa_constraints::Solver::new(copa_constraints::LmSettings {
                max_iterations: 20,
                ..Default::default()
            })
            .expect("valid settings");
            let _ = s.solve(&p);
        }
    }
});
