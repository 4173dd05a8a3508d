//! Helpers shared by copa's cross-crate integration tests.
//!
//! Tests that read the developers' shared data (`../shared` beside the checkout) find it with
//! [`shared_dir`], and skip with a printed reason when it is absent, so that a fresh clone passes on
//! a user's machine.

use std::path::PathBuf;

use copa_geom::mask::Mask;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The shared data folder: `COPA_SHARED_DIR` if set, else `shared/` beside the checkout.
/// `None` (after printing why) when it does not exist.
pub fn shared_dir(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("COPA_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("..").join("shared"));
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "SKIP {test}: shared data folder {} is absent",
            dir.display()
        );
        None
    }
}

/// The pixels of `mask` inside the inclusive box `(u0, v0)`-`(u1, v1)`.
pub fn mask_in_box(mask: &Mask, (u0, v0): (usize, usize), (u1, v1): (usize, usize)) -> Mask {
    Mask::from_fn(mask.width(), mask.height(), |u, v| {
        mask.get(u, v) && (u0..=u1).contains(&u) && (v0..=v1).contains(&v)
    })
}

/// The largest 4-connected component of a mask.
pub fn largest_component(mask: &Mask) -> Mask {
    let (w, h) = (mask.width(), mask.height());
    let mut label = vec![0usize; w * h];
    let mut best = (0usize, 0usize);
    let mut next = 0;
    for (u, v) in mask.pixels() {
        if label[v * w + u] != 0 {
            continue;
        }
        next += 1;
        let mut size = 0;
        let mut stack = vec![(u, v)];
        label[v * w + u] = next;
        while let Some((x, y)) = stack.pop() {
            size += 1;
            let neighbours = [
                (x.wrapping_sub(1), y),
                (x + 1, y),
                (x, y.wrapping_sub(1)),
                (x, y + 1),
            ];
            for (nx, ny) in neighbours {
                if nx < w && ny < h && mask.get(nx, ny) && label[ny * w + nx] == 0 {
                    label[ny * w + nx] = next;
                    stack.push((nx, ny));
                }
            }
        }
        if size > best.1 {
            best = (next, size);
        }
    }
    Mask::from_fn(w, h, |u, v| best.0 != 0 && label[v * w + u] == best.0)
}
