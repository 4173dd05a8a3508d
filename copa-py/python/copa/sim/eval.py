"""``python -m copa.sim eval``: the paper's Table I in simulation.

Runs every (task, seed, method) episode, prints a progress line per episode on stderr, then a
Markdown table (rows tasks, columns methods, success rates) and, as the last line on stdout, a JSON
summary ``{"bench":"sim","tasks":..,"trials":..,"success":{method: rate, ...}}``. With ``--out DIR``
it writes ``table.md`` and ``results.json`` (every episode: task, seed, method, success, the failed
stage, the message and the timings) there, and the image strips asked for with ``--video``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from copa.sim.episode import METHODS, run_episode
from copa.sim.tasks import TASKS

#: Column titles of the table, after the paper's Table I.
TITLES = {
    "copa": "CoPa",
    "no_coarse_to_fine": "w/o coarse-to-fine",
    "no_constraints": "w/o constraints",
    "rule_based": "w/o foundation model",
}


def _job(args: tuple) -> dict:
    task, seed, method, vlm, out, strip, captures, motion_view, fuse, hold = args
    o = run_episode(
        task, seed, method, vlm_spec=vlm, out=Path(out) if out else None, strip=strip, captures=captures,
        motion_view=motion_view, fuse_cameras=fuse, measure_hold=hold,
    )
    return o.to_json()


def table(results: list[dict], tasks: list[str], methods: list[str]) -> str:
    """The Markdown table of success rates: one row per task, one column per method, and a
    last row with the mean over tasks."""
    head = "| task | " + " | ".join(TITLES.get(m, m) for m in methods) + " |"
    rule = "|---|" + "---|" * len(methods)
    rows = [head, rule]
    for t in tasks:
        cells = []
        for m in methods:
            eps = [r for r in results if r["task"] == t and r["method"] == m]
            ok = sum(r["success"] for r in eps)
            cells.append(f"{ok}/{len(eps)}" if eps else "-")
        rows.append(f"| {t} | " + " | ".join(cells) + " |")
    rates = [f"{rate(results, m):.2f}" for m in methods]
    rows.append("| **overall** | " + " | ".join(rates) + " |")
    return "\n".join(rows)


def rate(results: list[dict], method: str) -> float:
    """The success rate of ``method`` over every episode it ran (0 when none)."""
    eps = [r for r in results if r["method"] == method]
    return sum(r["success"] for r in eps) / len(eps) if eps else 0.0


def failure_stages(results: list[dict]) -> dict[str, dict[str, int]]:
    """Failed stages counted per method, most common first."""
    out: dict[str, dict[str, int]] = {}
    for m in sorted({r["method"] for r in results}):
        c = Counter(r["stage"] for r in results if r["method"] == m and not r["success"])
        out[m] = dict(c.most_common())
    return out


def main(argv: list[str] | None = None) -> int:
    """The ``eval`` command; returns the process exit code."""
    p = argparse.ArgumentParser(prog="python -m copa.sim eval", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS), metavar="TASK")
    p.add_argument("--trials", type=int, default=10, help="seeded variations per task (seeds 0..N-1)")
    p.add_argument("--ablation", nargs="+", default=list(METHODS), choices=list(METHODS), metavar="METHOD",
                   help="methods to run: " + ", ".join(METHODS))
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--vlm", default=None, help="a real provider spec (openai:MODEL, ...) instead of the oracle")
    p.add_argument("--video", nargs="*", default=[], metavar="EPISODE",
                   help="image strips of these episodes (TASK-SEED-METHOD, or 'all')")
    p.add_argument("--captures", action="store_true", help="write both observations of each episode as MCAP")
    p.add_argument("--motion-view", choices=["after", "grasp"], default="grasp",
                   help="ground the motion on O0 with the grasp applied (grasp, the default) or on O1 after the lift (after)")
    p.add_argument("--fuse-cameras", action="store_true",
                   help="give the planner the second camera's points too")
    p.add_argument("--rigid-grasp", action="store_true",
                   help="take the grasp as rigid: do not measure how the object moved in the hand on O1")
    a = p.parse_args(argv)
    if a.trials < 1 or a.workers < 1:
        p.error("--trials and --workers must be at least 1")
    if (a.video or a.captures) and a.out is None:
        p.error("--video and --captures need --out")
    if a.out is not None:
        a.out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for t in a.tasks:
        for s in range(a.trials):
            for m in a.ablation:
                name = f"{t}-{s}-{m}"
                strip = "all" in a.video or name in a.video
                jobs.append((t, s, m, a.vlm, str(a.out) if a.out else None, strip, a.captures, a.motion_view,
                             a.fuse_cameras, not a.rigid_grasp))
    results: list[dict] = []
    start = time.perf_counter()

    def progress(r: dict) -> None:
        n = len(results)
        ok = sum(x["success"] for x in results)
        mark = "ok" if r["success"] else f"failed at {r['stage']}"
        bar = "#" * (30 * n // len(jobs))
        print(f"[{bar:<30}] {n}/{len(jobs)} ({ok} ok, {time.perf_counter() - start:.0f} s)  "
              f"{r['task']}-{r['seed']}-{r['method']}: {mark}", file=sys.stderr, flush=True)

    if a.workers == 1:
        for j in jobs:
            results.append(_job(j))
            progress(results[-1])
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(a.workers, mp_context=mp.get_context("spawn")) as pool:
            futures = [pool.submit(_job, j) for j in jobs]
            for f in as_completed(futures):
                results.append(f.result())
                progress(results[-1])
    order = {(t, s, m): k for k, (t, s, m, *_rest) in enumerate(jobs)}
    results.sort(key=lambda r: order[(r["task"], r["seed"], r["method"])])
    md = table(results, a.tasks, a.ablation)
    stages = failure_stages(results)
    print(md)
    print()
    for m, c in stages.items():
        if c:
            print(f"failed stages, {TITLES.get(m, m)}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    summary = {
        "bench": "sim",
        "tasks": len(a.tasks),
        "trials": a.trials,
        "success": {m: round(rate(results, m), 3) for m in a.ablation},
    }
    settings = {"motion_view": a.motion_view, "fuse_cameras": a.fuse_cameras, "vlm": a.vlm or "oracle",
                "rigid_grasp": a.rigid_grasp}
    if a.out is not None:
        (a.out / "table.md").write_text(md + "\n")
        (a.out / "results.json").write_text(
            json.dumps({"summary": summary, "settings": settings, "failure_stages": stages, "episodes": results}, indent=1) + "\n"
        )
    print(json.dumps(summary, separators=(",", ":")))
    return 0

