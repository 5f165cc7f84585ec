"""The ``marl-attn`` command line.

Subcommands: ``train [SCENARIO]`` trains the three phases and writes the report;
``evaluate RUN_DIR`` / ``plot RUN_DIR`` redo a run's evaluation or figures; ``probe
RUN_DIR`` measures what each learner learned on advisor-labelled states;
``sweep SCENARIO...`` runs many trainings as Ray tasks and one report; ``compare
SWEEP_DIR...`` draws several sweeps' variants side by side;
``validate FILE...`` checks scenario files; ``snapshot [SCENARIO] --out FILE.png``
draws the road and the robot's camera view; ``teleop`` lets a person drive phase 1 at the
keyboard or join a run as the corrector (:mod:`marl_attn.training.teleop`); ``bench world`` /
``bench env`` / ``bench learner`` time the world's step, the env's own cost over it, and the
learners.
Errors a user can cause are one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from marl_attn import __version__


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="marl-attn",
        description="Concurrent learning of task and attention control on an E-puck road.",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    t = sub.add_parser(
        "train",
        help="train the three phases, evaluate, write report.md, summary.json and figures",
        description="Train on a scenario (default: the paper's), evaluate the ACL and the "
        "baselines greedily, and write the report. Example: marl-attn train paper --seed 1",
    )
    t.add_argument("scenario", nargs="?", default="paper", help="bundled name or YAML path")
    t.add_argument("--out", default=None, help="run directory (default runs/SCENARIO-TIME)")
    t.add_argument("--seed", type=int, default=0, help="seed of the run")
    t.add_argument("--quick", action="store_true", help="a short schedule (tests, tutorials)")
    t.add_argument("--resume", action="store_true", help="continue a stopped run in --out")
    t.add_argument(
        "--demo", metavar="FILE", default=None,
        help="phase 1 replays this recorded drive (marl-attn teleop --record) in place of the "
        "scripted advisor",
    )  # fmt: skip
    t.add_argument(
        "--pause-at", type=int, choices=[2, 3], default=None, metavar="PHASE",
        help="stop with a checkpoint when phase 2 or 3 begins (join it with marl-attn teleop "
        "--join, continue it with --resume)",
    )  # fmt: skip
    t.add_argument("--no-progress", action="store_true", help="no progress bars")
    t.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
        help="change a scenario field for this run (VALUE in YAML), e.g. --set "
        "learner.acl.penalty=30 or --set 'perception.gist=[lde_mn, lde_ir]'; repeatable",
    )  # fmt: skip

    e = sub.add_parser(
        "evaluate",
        help="re-evaluate a run's checkpoint and rewrite its report",
        description="Example: marl-attn evaluate runs/paper-20261213-120000 --episodes 5",
    )
    e.add_argument("run_dir", help="a run directory written by marl-attn train")
    e.add_argument("--episodes", type=int, default=None, help="greedy episodes per policy")

    pr = sub.add_parser(
        "probe",
        help="agreement of each learner with the advisor on a fixed set of states",
        description="Probe a run's trained policies on a fixed, seeded set of states of its "
        "road labelled by the scripted advisor (on its path, off it, other robots near): the "
        "share of states where each LDE alone, the seven-LDE product, the full observer, the "
        "ACL and the max-expertness fusion choose the advisor's action, by situation, and "
        "the ACL's consultations there. Writes RUN_DIR/probe.json and the report's probe "
        "section. Example: marl-attn probe runs/paper-20261213-120000",
    )
    pr.add_argument("run_dir", help="a run directory written by marl-attn train")
    pr.add_argument("--states", type=int, default=None, metavar="N",
                    help="states in the set (default 600; 90 for a --quick run)")  # fmt: skip

    pl = sub.add_parser(
        "plot",
        help="redraw a run's figures and report from its files",
        description="Example: marl-attn plot runs/paper-20261213-120000",
    )
    pl.add_argument("run_dir", help="a run directory written by marl-attn train")

    v = sub.add_parser("validate", help="check scenario files; print ok or one line a problem")
    v.add_argument("files", nargs="+", metavar="FILE", help="scenario YAML files")

    s = sub.add_parser("snapshot", help="draw the road, the robot and its camera view")
    s.add_argument("scenario", nargs="?", default="paper", help="bundled name or YAML path")
    s.add_argument("--out", default="snapshot.png", help="PNG file to write")
    s.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    s.add_argument(
        "--arc-length", type=float, default=None, help="[m] put the robot this far along the road"
    )
    s.add_argument("--lane", type=int, default=None, help="put the robot on this lane (0 right)")
    s.add_argument("--steps", type=int, default=0, help="drive this many medium steps first")

    _teleop_parser(sub)

    b = sub.add_parser(
        "bench", help="time the world, the env or the learner (one JSON line at the end)"
    )
    b.add_argument("target", choices=["world", "env", "learner"], help="what to time")
    b.add_argument("--scenario", default="paper", help="bundled name or YAML path")
    b.add_argument("--steps", type=int, default=2000, help="world steps per mode")
    w = sub.add_parser(
        "sweep",
        help="train a run per scenario, seed and parameter value as Ray tasks; one report",
        description="Train one run per (scenario, parameter values, seed) as Ray tasks, on a "
        "local Ray cluster or an existing one, and write OUT/sweep.md and OUT/sweep.json "
        "(per scenario and policy the interquartile mean over seeds with a 95% stratified-"
        "bootstrap interval, the failure rate pooled over seeds with its Wilson interval, the "
        "per-seed table). Started again with the same arguments, it skips the finished runs "
        "and resumes the others. Needs Ray and rliable: pip install 'marl-attn[sweep]'. "
        "Example: marl-attn sweep paper winding --seeds 0-9 --param learner.acl.penalty=20,40 "
        "--out runs/sweep",
    )
    w.add_argument("scenarios", nargs="+", metavar="SCENARIO", help="bundled names or YAML paths")
    w.add_argument(
        "--seeds", default=None, metavar="N|A-B",
        help="seeds 0 .. N-1 each (default 3), or seeds A to B (0-9)",
    )  # fmt: skip
    w.add_argument("--seed-list", default=None, metavar="S1,S2,...",
                   help="these seeds each (3,7,11), in place of --seeds")  # fmt: skip
    w.add_argument(
        "--param", action="append", default=[], metavar="KEY=V1,V2",
        help="a dotted scenario field and its values (YAML scalars); repeat for a grid",
    )  # fmt: skip
    w.add_argument("--address", default=None, help="join this Ray cluster (auto, HOST:PORT)")
    w.add_argument("--num-cpus", type=int, default=None, metavar="K", help="local cluster CPUs")
    w.add_argument("--out", default="runs/sweep", help="sweep directory (default runs/sweep)")
    w.add_argument("--quick", action="store_true", help="short schedules (tests, tutorials)")
    w.add_argument("--retries", type=int, default=2, help="further attempts of a failing run")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")

    from marl_attn.analysis.sweep_report import HEADLINE

    c = sub.add_parser(
        "compare",
        help="several sweeps side by side: a figure of two headline numbers, a table of medians",
        description="Draw every variant (scenario and parameter values) of the given sweep "
        "directories as its seeds and its median on two headline numbers (default: ACL "
        "consultations against collisions; a cross marks a seed under one lap), and print a "
        "markdown table of the medians. Example: marl-attn compare runs/sweepA runs/sweepB "
        "--label recipe --label 'penalty 50' --bar 2.5,0.1 --out frontier.png",
    )
    c.add_argument("sweeps", nargs="+", metavar="SWEEP_DIR", help="directories of marl-attn sweep")
    c.add_argument("--out", default="compare.png", help="PNG file to write (default compare.png)")
    c.add_argument(
        "--label", action="append", default=[], metavar="NAME",
        help="name the variants in order (one per variant; default: the parameter values)",
    )  # fmt: skip
    c.add_argument("--x", default="acl_consultations_per_motor_step", choices=list(HEADLINE),
                   help="headline number on the x axis (default: ACL consultations)")  # fmt: skip
    c.add_argument("--y", default="acl_collisions_per_episode", choices=list(HEADLINE),
                   help="headline number on the y axis (default: ACL collisions)")  # fmt: skip
    c.add_argument("--bar", default=None, metavar="X,Y", help="draw a target's lines, e.g. 2.5,0.1")
    return ap


def _overrides(items: list[str]) -> dict:
    """``--set KEY=VALUE`` options as dotted scenario overrides (each value parsed as YAML,
    within the bounds of a scenario file)."""
    from marl_attn.scenario import ScenarioError
    from marl_attn.scenario.yaml_lines import parse_value

    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE like learner.acl.penalty=30")
        try:
            out[key] = parse_value(text, name=f"--set {key} (its value)")
        except ScenarioError as e:
            raise ValueError(e.problems[0]) from None
    return out


def _teleop_parser(sub) -> None:
    k = sub.add_parser(
        "teleop",
        help="drive phase 1 yourself and record it, or join a run's phase 2 or 3 as the "
        "corrector (PyBullet GUI, keyboard)",
        description="Drive the E-puck yourself in the PyBullet GUI with the paper's keys: up "
        "arrow fast, left and right arrows turn, m medium, s slow. With --record FILE you "
        "drive phase 1 (the last key pressed holds) and the drive is written to FILE at the "
        "end (a demo: train from it with marl-attn train --demo FILE). With --join RUN_DIR "
        "you continue a stopped run's phase 2 or 3 from its checkpoint as the corrector: hold "
        "a key down to step in, let go and the learners drive; metrics continue in RUN_DIR "
        "(interventions counted), a checkpoint follows every episode, and your corrections "
        "are written to a corrections file. Needs a display. Examples: marl-attn teleop paper "
        "--record my_drive.npz --episodes 2; marl-attn teleop --join runs/mine --episodes 1",
    )
    k.add_argument("scenario", nargs="?", default=None,
                   help="bundled name or YAML path, with --record (default paper)")  # fmt: skip
    k.add_argument(
        "--record", metavar="FILE", default=None,
        help="the demo file to write; with --join, the corrections file (default "
        "RUN_DIR/corrections-phaseP-episodeK.npz)",
    )  # fmt: skip
    k.add_argument("--join", metavar="RUN_DIR", default=None,
                   help="continue this run's phase 2 or 3 as the corrector")  # fmt: skip
    k.add_argument(
        "--episodes", type=int, default=None, metavar="N",
        help="episodes to drive (default: 1 with --record, the rest of training with --join)",
    )  # fmt: skip
    k.add_argument("--seed", type=int, default=None, metavar="S",
                   help="seed of the first recorded episode, then +1 each (default 0)")  # fmt: skip
    k.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="cut each recorded episode after this many motor steps")  # fmt: skip
    k.add_argument(
        "--speed", type=float, default=1.0, metavar="X",
        help="times real time (default 1: one control period of wall time a motor step)",
    )  # fmt: skip
    k.add_argument(
        "--noise", type=float, default=0.0, metavar="P",
        help="with --record: the probability that a random action runs instead of yours "
        "(default 0)",
    )  # fmt: skip


DRIVE_KEYS = (
    "drive in the PyBullet window: up arrow fast, left and right arrows, m medium, s slow "
    "(the last key holds); Ctrl-C stops and writes nothing"
)
JOIN_KEYS = (
    "correct the learners in the PyBullet window: hold the up arrow (fast), the left or right "
    "arrow, m (medium) or s (slow) to step in, let go to let them drive; Ctrl-C stops and "
    "keeps the episodes that ended"
)


def _teleop(args) -> int:
    from marl_attn.training import teleop

    if args.join is not None:
        only = (("SCENARIO", args.scenario), ("--seed", args.seed),
                ("--max-steps", args.max_steps), ("--noise", args.noise or None))  # fmt: skip
        given = [flag for flag, value in only if value is not None]
        if given:
            raise ValueError(f"{', '.join(given)}: only with --record (--join continues the "
                             "run's own scenario)")  # fmt: skip
        s = teleop.join(args.join, episodes=args.episodes, record=args.record, speed=args.speed,
                        on_ready=lambda: print(JOIN_KEYS, flush=True))  # fmt: skip
        st = s["state"]
        again = (f"marl-attn train {args.join}/scenario.json --out {args.join} --seed "
                 f"{st['seed']}{' --quick' if st['quick'] else ''} --resume")  # fmt: skip
        print(f"joined {args.join}: {s['episodes']} episode(s), {s['interventions']} "
              f"interventions in {s['motor_steps']} motor steps; corrections in "
              f"{s['corrections']}; " + ("training is done" if st["done"] else
                                        f"continue with: {again}"))  # fmt: skip
        return 0
    if args.record is None:
        raise ValueError("give --record FILE (drive phase 1 and record it) or --join RUN_DIR")
    s = teleop.record(args.scenario or "paper", args.record, episodes=args.episodes or 1,
                      seed=args.seed or 0, max_steps=args.max_steps, speed=args.speed,
                      noise=args.noise,
                      on_ready=lambda: print(DRIVE_KEYS, flush=True))  # fmt: skip
    print(f"recorded {s['episodes']} episode(s), {s['steps']} motor steps by the "
          f"{s['advisor']} advisor, to {s['path']}")  # fmt: skip
    return 0


def _check_run_dir(run_dir: str, checkpoint: bool) -> None:
    """One line if ``run_dir`` is not a run that ``evaluate`` (``checkpoint``) or ``plot`` reads."""
    path = Path(run_dir)
    if not path.is_dir():
        raise ValueError(f"{run_dir}: no such directory; give a run directory of marl-attn train")
    for need in ["scenario.json", "metrics.jsonl"] + (["checkpoint"] if checkpoint else []):
        if not (path / need).exists():
            raise ValueError(f"{run_dir} is not a marl_attn run (no {need}); give a run "
                             "directory written by marl-attn train")  # fmt: skip


def _seeds(args):
    """The sweep's seeds: ``--seed-list``, else ``--seeds`` (a count or a range), else 3."""
    from marl_attn.experiments.sweep import parse_seed_list, parse_seeds

    if args.seed_list is not None and args.seeds is not None:
        raise ValueError("give --seeds or --seed-list, not both")
    if args.seed_list is not None:
        return parse_seed_list(args.seed_list)
    return parse_seeds(args.seeds or "3")


def _fixed_start_notes(files) -> None:
    """One line for each valid scenario whose greedy episodes are all the same drive."""
    from marl_attn.scenario import ScenarioError, load_scenario
    from marl_attn.training.evaluation import fixed_start_note

    for path in files:
        try:
            note = fixed_start_note(load_scenario(path))
        except (ScenarioError, OSError, ValueError):
            continue  # validate_files said what is wrong with it
        if note:
            print(f"note: {path}: {note}")


def _fixed_start_note_of_run(run_dir) -> None:
    from marl_attn.training.checkpoints import run_scenario
    from marl_attn.training.evaluation import fixed_start_note

    scenario = run_scenario(run_dir)
    note = fixed_start_note(scenario)
    if note:
        print(f"note: {run_dir} ({scenario.name}): {note}")


def _probe(args) -> int:
    from marl_attn.analysis.probe_tables import summary_line, table, turn_table
    from marl_attn.training.probe import probe_run

    if args.states is not None and args.states < 3:
        raise ValueError(f"--states must be at least 3 (a third of each kind), got {args.states}")
    result = probe_run(args.run_dir, n=args.states)
    print("\n".join(table(result)))
    print()
    print("\n".join(turn_table(result)))
    print(summary_line(result))
    print(f"probed {result['states']} states in {result['seconds']:.1f} s; wrote "
          f"{args.run_dir}/probe.json")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from marl_attn.scenario import ScenarioError

    try:
        if args.command == "train":
            from marl_attn.training.main_job import train

            if args.resume and args.out is None:
                raise ValueError("--resume needs --out RUN_DIR (the run to continue)")
            summary = train(
                args.scenario,
                out=args.out,
                seed=args.seed,
                quick=args.quick,
                resume=args.resume,
                progress=not args.no_progress,
                command="marl-attn " + " ".join(argv if argv is not None else sys.argv[1:]),
                overrides=_overrides(args.overrides),
                demo=args.demo,
                pause_at=args.pause_at,
            )
            if summary.get("paused"):
                st, out = summary["state"], summary["run"]["run_dir"]
                print(f"paused at phase {st['phase']} episode {st['episode']}: checkpoint in "
                      f"{out}; join it with marl-attn teleop --join {out}, or continue with "
                      "--resume")  # fmt: skip
                return 0
            acl = summary.get("acl", {})
            print(
                f"ACL: {acl.get('consultations_per_motor_step', float('nan')):.2f} "
                f"consultations / motor step, motor reward / step "
                f"{acl.get('motor_reward_per_step', float('nan')):.3f}; report in "
                f"{summary['run'].get('run_dir', '')}"
            )
            return 0
        if args.command == "sweep":
            from marl_attn.analysis.sweep_report import REPORT
            from marl_attn.experiments.sweep import run_sweep

            index = run_sweep(
                args.scenarios, args.out, seeds=_seeds(args), params=args.param,
                quick=args.quick, address=args.address, num_cpus=args.num_cpus,
                retries=args.retries, progress=not args.no_progress,
                command="marl-attn " + " ".join(argv if argv is not None else sys.argv[1:]),
            )  # fmt: skip
            c = index["counts"]
            print(f"sweep: {c['done']} of {c['runs']} runs done, {c['failed']} failed; "
                  f"report in {args.out}/{REPORT}")  # fmt: skip
            return 1 if c["failed"] else 0
        if args.command == "compare":
            from marl_attn.experiments import compare

            bar = compare.parse_bar(args.bar)
            found = compare.variants(args.sweeps, args.label)
            path = compare.figure(found, args.out, x=args.x, y=args.y, bar=bar)
            print(compare.table(found), end="")
            print(f"wrote {path}")
            return 0
        if args.command in ("evaluate", "plot"):
            from marl_attn.training.run_files import evaluate_run, plot_run

            _check_run_dir(args.run_dir, checkpoint=args.command == "evaluate")
            if args.command == "evaluate":
                if args.episodes is not None and args.episodes < 1:
                    raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
                _fixed_start_note_of_run(args.run_dir)
                path = evaluate_run(args.run_dir, episodes=args.episodes)
            else:
                path = plot_run(args.run_dir)
            print(f"wrote {path}")
            return 0
        if args.command == "probe":
            return _probe(args)
        if args.command == "teleop":
            return _teleop(args)
        if args.command == "validate":
            from marl_attn.scenario.io import validate_files

            code = validate_files(args.files)
            _fixed_start_notes(args.files)
            return code
        if args.command == "snapshot":
            from marl_attn.analysis.pictures import snapshot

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
            from marl_attn.experiments import bench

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
    except KeyboardInterrupt:
        print(f"marl-attn {args.command}: interrupted", file=sys.stderr)
        return 130
    except (OSError, ValueError) as e:
        print(f"marl-attn {args.command}: {e}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    sys.exit(main())
