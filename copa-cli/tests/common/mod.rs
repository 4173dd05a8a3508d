//! What the CLI tests share: the workspace root and a runner for the `copa` binary.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The workspace root (the binary runs there, so fixture paths are relative to it).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs `copa` with `args` in the workspace root and collects its output.
pub fn copa(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("copa runs")
}
