"""``python -m copa.sim``: ``eval`` runs the closed-loop evaluation, ``render TASK SEED`` writes a
task scene's two camera views as PNG."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    """Dispatches to the subcommand; returns the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print("usage: python -m copa.sim {eval,render} ...\n\n"
              "  eval [--tasks ...] [--trials N] [--ablation ...] [--workers N] [--out DIR] [--video EPISODE ...]\n"
              "  render TASK SEED OUT.png")
        return 0 if args else 2
    if args[0] == "eval":
        from copa.sim.eval import main as eval_main

        return eval_main(args[1:])
    if args[0] == "render":
        if len(args) != 4:
            print("usage: python -m copa.sim render TASK SEED OUT.png", file=sys.stderr)
            return 2
        import numpy as np

        from copa.sim.episode import load
        from copa.sim.images import write_png

        try:
            scene = load(args[1], int(args[2]))
        except (KeyError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        views = [scene.world.render(c)[0] for c in scene.world.cameras]
        write_png(args[3], np.concatenate(views, axis=1))
        scene.close()
        return 0
    print(f"error: unknown command '{args[0]}' (eval, render)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
