//! Records the transcript the README's first command replays: the pipeline on the shipped
//! tabletop capture for "hammer the nail into the block", answered by the ground-truth oracle
//! (`copa::oracle`) from the capture's part masks, with the settings `copa run` uses by default
//! (seed 0).
//!
//! `cargo run -p copa --example record_tabletop -- fixtures/vlm/tabletop_pipeline.jsonl`

use std::path::{Path, PathBuf};

use copa::oracle::{OracleTask, oracle};
use copa::{PipelineSettings, View, run};
use copa_capture::folder::CaptureFolder;
use copa_perception::import::read_mask_folder;
use copa_vlm::{Blocking, Recorder};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: record_tabletop TRANSCRIPT.jsonl")?,
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = root.join("fixtures/captures/tabletop");
    let capture = CaptureFolder::open(&dir)?;
    let name = capture.frames().first().ok_or("no frame")?.clone();
    let view = View::from_frame(&capture.load(&name)?)?;
    let settings = PipelineSettings::seeded(0);
    let task = OracleTask {
        grasp_part: "hammer_handle".into(),
        task_parts: vec!["hammer_head".into(), "nail".into()],
        constraints: copa::oracle::HAMMER_CONSTRAINTS.into(),
    };
    let truth = read_mask_folder(&dir.join("masks"))?;
    if out.exists() {
        std::fs::remove_file(&out)?;
    }
    let images = copa_vlm::transcript::images_dir(&out);
    if images.is_dir() {
        std::fs::remove_dir_all(&images)?;
    }
    let vlm = Blocking::new(Recorder::new(
        oracle(&view, &settings.grasp, truth, task)?,
        &out,
    )?)?;
    let r = run(
        &vlm,
        "hammer the nail into the block",
        &view,
        &view,
        &settings,
    )
    .map_err(|f| f.to_string())?;
    println!(
        "recorded {} exchanges into {}",
        r.trace.exchanges.len(),
        out.display()
    );
    Ok(())
}
