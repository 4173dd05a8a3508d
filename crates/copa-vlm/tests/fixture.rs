//! The shipped demo transcript (`fixtures/vlm/tabletop_hammer.jsonl`) replays with today's prompts.
//!
//! The transcript holds scripted answers (no real model) to CoPa's questions about the example
//! capture, so demos and pipeline tests can run offline. When a prompt template changes, the
//! request keys change and this test fails; record the transcript again with
//! `COPA_RECORD_FIXTURES=1 cargo test -p copa-vlm --test fixture`.

use std::path::PathBuf;

use copa_vlm::answers::{ConstraintLines, MarkAnswer};
use copa_vlm::{Blocking, Image, Recorder, Replay, Reply, Scripted, Vlm, VlmError, prompts};

const INSTRUCTION: &str = "hammer the nail into the block";
const ELEMENTS: &str = "- Surface 1: the striking face of the hammer head (held)\n\
                        - Vector 2: the hammer handle, from the hand towards the head (held)\n\
                        - Vector 3: the nail, from its tip up to its head";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn transcript() -> PathBuf {
    root().join("fixtures/vlm/tabletop_hammer.jsonl")
}

fn image() -> Image {
    let path = root().join("fixtures/captures/tabletop/color_0.png");
    let bytes = std::fs::read(&path).expect("the example capture is in the repository");
    Image::from_encoded(bytes, "color_0.png").expect("png")
}

/// The answers a careful model would give for the example scene.
fn scripted() -> Scripted {
    Scripted::new("tabletop-demo", |req, _| {
        let text = req.messages[0].text();
        let answer = match req.label.as_str() {
            "grasp_object" => {
                "Mark 4 is the hammer, the tool that drives the nail.\nObject Label: [4]"
            }
            "grasp_part" => {
                r#"{"analysis": "Part 1 is the long handle; the head is part 2.", "labels": [1]}"#
            }
            "task_objects" => {
                r#"{"analysis": "The hammer strikes the nail (mark 5).", "labels": [4, 5]}"#
            }
            "task_parts" if text.contains("close-up of the nail") => {
                r#"{"analysis": "The nail's shaft gives the striking direction.", "labels": [1]}"#
            }
            "task_parts" => {
                r#"{"analysis": "The head's face hits; the handle sets the swing.", "labels": [2, 1]}"#
            }
            "constraints" => {
                "The face of the hammer must come down onto the nail head from above.\n\
                 <Start Constraint>\n\
                 Vector 2 is parallel to the table surface.\n\
                 The target position of Point 1 is 5 cm along Vector 3 from Point 3's current position.\n\
                 <End Constraint>\n\
                 <Start Subsequent Actions>\n\
                 move down 5 cm\n\
                 <End Subsequent Actions>"
            }
            other => {
                return Err(VlmError::Scripted {
                    reason: format!("no demo answer for {other}"),
                });
            }
        };
        Ok(Reply::text(answer, "scripted-demo"))
    })
}

struct Answers {
    grasp_object: MarkAnswer,
    grasp_part: MarkAnswer,
    task_objects: MarkAnswer,
    hammer_parts: MarkAnswer,
    nail_parts: MarkAnswer,
    constraints: ConstraintLines,
}

fn run(vlm: &Blocking<impl Vlm>) -> Answers {
    let img = image();
    let ask = |q: prompts::Question<copa_vlm::answers::MarkParser>| {
        vlm.ask(&q.request, &q.parser).expect("mark answer").value
    };
    let c = prompts::constraint_lines(INSTRUCTION, "the hammer", ELEMENTS, &img).expect("q");
    Answers {
        grasp_object: ask(prompts::grasp_object(INSTRUCTION, &img, 6).expect("q")),
        grasp_part: ask(prompts::grasp_part(INSTRUCTION, "the hammer", &img, 3).expect("q")),
        task_objects: ask(prompts::task_objects(INSTRUCTION, "the hammer", &img, 6).expect("q")),
        hammer_parts: ask(prompts::task_parts(INSTRUCTION, "the hammer", &img, 3).expect("q")),
        nail_parts: ask(prompts::task_parts(INSTRUCTION, "the nail", &img, 2).expect("q")),
        constraints: vlm.ask(&c.request, &c.parser).expect("constraints").value,
    }
}

#[test]
fn the_demo_transcript_replays_offline() {
    let path = transcript();
    if std::env::var_os("COPA_RECORD_FIXTURES").is_some() {
        let _ = std::fs::remove_file(&path);
        let _ = std::fs::remove_dir_all(copa_vlm::transcript::images_dir(&path));
        let rec = Recorder::new(scripted(), &path).expect("recorder");
        run(&Blocking::new(rec).expect("runtime"));
    }
    let replay = Replay::open(&path).expect("the demo transcript is in the repository");
    assert_eq!(replay.len(), 6);
    let a = run(&Blocking::new(replay).expect("runtime"));
    assert_eq!(a.grasp_object.labels, vec![4]);
    assert_eq!(a.grasp_part.labels, vec![1]);
    assert_eq!(a.task_objects.labels, vec![4, 5]);
    assert_eq!(a.hammer_parts.labels, vec![2, 1]);
    assert_eq!(a.nail_parts.labels, vec![1]);
    assert_eq!(a.constraints.constraints.len(), 2);
    assert_eq!(a.constraints.actions, vec!["move down 5 cm"]);
    let summary = copa_vlm::transcript::summarize(&path).expect("summary");
    assert!(
        summary.missing_images.is_empty(),
        "{:?}",
        summary.missing_images
    );
    assert_eq!(summary.images, 1);
}
