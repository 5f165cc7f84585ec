"""The ``marl-attn`` command line.

Subcommands: ``validate FILE...`` checks scenario files; ``snapshot [SCENARIO] --out FILE.png``
draws the road and the robot's camera view; ``bench world`` / ``bench env`` / ``bench learner``
time the world's step, the env's own cost over it, and the learners.
Errors a user can cause are one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="marl-attn",
        description="Concurrent learning of task and attention control on an E-puck road.",
    )
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    v = sub.add_parser("validate", help="check scenario files; print ok or one line a problem")
    v.add_argument("files", nargs="+", metavar="FILE")

    s = sub.add_parser("snapshot", help="draw the road, the robot and its camera view")
    s.add_argument("scenario", nargs="?", default="paper", help="bundled name or YAML path")
    s.add_argument("--out", default="snapshot.png", help="PNG file to write")
    s.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    s.add_argument(
        "--arc-length", type=float, default=None, help="[m] put the robot this far along the road"
    )
    s.add_argument("--lane", type=int, default=None, help="put the robot on this lane (0 right)")
    s.add_argument("--steps", type=int, default=0, help="drive this many medium steps first")

    b = sub.add_parser(
        "bench", help="time the world, the env or the learner (one JSON line at the end)"
    )
    b.add_argument("target", choices=["world", "env", "learner"], help="what to time")
    b.add_argument("--scenario", default="paper", help="bundled name or YAML path")
    b.add_argument("--steps", type=int, default=2000, help="world steps per mode")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from marl_attn.scenario import ScenarioError

    try:
        if args.command == "validate":
            from marl_attn.scenario_io import validate_files

            return validate_files(args.files)
        if args.command == "snapshot":
            from marl_attn.pictures import snapshot

            path = snapshot(
                args.scenario,
                args.out,
                seed=args.seed,
                arc_length=args.arc_length,
                lane=args.lane,
                steps=args.steps,
            )
            print(f"wrote {path}")
            return 0
        if args.command == "bench":
            from marl_attn import bench

            run = {
                "world": bench.bench_world,
                "env": bench.bench_env,
                "learner": bench.bench_learner,
            }[args.target]
            if args.steps < 1:
                raise ValueError(f"--steps must be at least 1, got {args.steps}")
            run(args.scenario, steps=args.steps)
            return 0
    except ScenarioError as e:
        for line in e.problems:
            print(line, file=sys.stderr)
        return 2
    except (OSError, ValueError) as e:
        print(f"marl-attn {args.command}: {e}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
