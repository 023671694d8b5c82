"""The ``xperience`` command line.

    xperience run WORLD [--out PATH] [--seed N] [--max-sim-s S] [--spawn | --connect ADDR]
    xperience validate WORLD
    xperience tree TASK [--dot]
    xperience worlds
    xperience bench sim [--json PATH]
    xperience coach SKILL [--world W] [--out PATH] [--store DIR]

Bad input (a malformed world file, an out-of-range option) prints one ``error: ...`` line on
standard error and exits with status 2, having written nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import py_trees
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from app.bench import STUDIES, run_benchmark
from app.coaching import run_coached
from app.coaching.grasp import coach_grasps
from app.coaching.push import coach_push
from app.coaching.reach import SKILLS, coach_skill
from app.telemetry import LiveViewer
from app.world import WorldFileError, load_world, shipped_worlds
from behaviours.trees import TREE_FACTORIES, TaskContext, create_tree

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every other bad input
        self.exit(EXIT_USAGE, f"error: {message} (see '{self.prog} --help')\n")


def _stderr_console():
    return Console(stderr=True)


def cmd_run(args: argparse.Namespace) -> int:
    """Run a world file under its task's behaviour tree; write a Rerun recording and a summary."""
    console = _stderr_console()
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task(Path(args.world).stem, total=None)

        def progress(sim_s: float, limit_s: float) -> None:
            bar.update(task, completed=sim_s, total=limit_s)

        live = LiveViewer(spawn=args.spawn, connect=args.connect) if (args.spawn or args.connect) else None
        result = run_coached(args.world, args.out, args.seed, args.max_sim_s, progress,
                             coach_progress=lambda line: console.print(line, highlight=False), live=live)
    summary = result.summary
    figures = {
        k: v for k, v in summary.items() if k not in {"status", "task", "world", "seed", "recording", "final_object_poses"}
    }
    print(json.dumps(figures, sort_keys=True))
    print(
        f"{summary['status']}: task {summary['task']} on {summary['world']} in {summary['sim_s']:.2f} s simulated "
        f"({summary['wall_s']:.1f} s wall); recording {result.recording} "
        f"(open it with: .venv/bin/rerun {result.recording}); summary {result.summary_path}"
    )
    return EXIT_OK if summary["status"] == "SUCCESS" else EXIT_FAILED


def cmd_validate(args: argparse.Namespace) -> int:
    """Check a world file against the schema and exit (0 valid, 2 invalid)."""
    world = load_world(args.world)
    print(f"ok: {args.world}: task {world.task.name}, {len(world.objects)} objects, seed {world.seed}")
    return EXIT_OK


def cmd_tree(args: argparse.Namespace) -> int:
    """Print a task's behaviour tree as built by its factory, without a simulator."""
    root = create_tree(args.task, TaskContext())
    if args.dot:
        print(py_trees.display.dot_tree(root).to_string())
    else:
        print(py_trees.display.unicode_tree(root))
    return EXIT_OK


def cmd_worlds(args: argparse.Namespace) -> int:
    for path, description in shipped_worlds():
        print(f"{path.stem:<24} {description}")
    return EXIT_OK


def cmd_coach(args: argparse.Namespace) -> int:
    """Coach a skill in simulation: guided demonstrations -> DMPs -> MPG, stored in the experience store."""
    console = _stderr_console()
    with Progress(
        TextColumn("[bold]coaching {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("demonstrations"),
        TimeElapsedColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as bar:
        task = bar.add_task(args.skill, total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        if args.skill in ("push_left", "push_right"):  # the exploration's push skills (app.coaching.push)
            world = args.world if args.world != str(Path("worlds") / "tabletop.toml") else str(Path("worlds") / "explore.toml")
            pushed = coach_push(args.skill, world, args.store, progress).summary
        elif args.skill == "grasp":  # the left and right grasp libraries of the reach task (app.coaching.grasp)
            world = args.world if args.world != str(Path("worlds") / "tabletop.toml") else str(Path("worlds") / "reach_static.toml")
            g = coach_grasps(world, args.store, out=args.out, progress=progress)
        else:
            result = coach_skill(args.skill, args.world, args.out, args.store, progress)
    if args.skill in ("push_left", "push_right"):
        print(f"{pushed['status']}: {pushed['n_demonstrations']} push demonstrations of {args.skill} (push end within "
              f"{pushed['push_end_error_mm_max']:.1f} mm, MPG goal error {pushed['mpg_goal_error_mm_mean']:.2f} mm mean); "
              f"model {pushed['store']['model']}")
        return EXIT_OK
    if args.skill == "grasp":
        print(f"{g['status']}: {g['n_demonstrations']} grasp demonstrations ("
              + ", ".join(f"{side} {f['n_demonstrations']}, hand within {f['reach_error_mm_max']:.2f} mm" for side, f in g["sides"].items())
              + f"); models {', '.join(g['store'].values())}; recording {g['recording']}")
        return EXIT_OK
    s = result.summary
    print(
        f"{s['status']}: {s['n_demonstrations']} demonstrations of {s['skill']} "
        f"(hand within {s['reach_error_mm_max']:.2f} mm of the targets, stereo error {s['vision_error_mm_mean']:.1f} mm mean); "
        f"model {result.files['model']}; recording {result.recording} (open it with: .venv/bin/rerun {result.recording}); "
        f"summary {result.summary_path}"
    )
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    return run_benchmark(args.study, args.json)


def bench_studies() -> dict[str, str]:
    """Study name -> one-line description, without importing any study's heavy dependencies."""
    return {name: description for name, (description, _) in STUDIES.items()}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="xperience",
        description="Simulated Xperience robot (D4.1.1): run world files under a behaviour tree, recorded to Rerun.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    run = commands.add_parser("run", help="run a world file and write a Rerun recording", description=cmd_run.__doc__)
    run.add_argument("world", metavar="WORLD", help="world file (worlds/*.toml)")
    run.add_argument("--out", metavar="PATH", help="recording path (default: recordings/<world>.rrd)")
    run.add_argument("--seed", type=int, metavar="N", help="override the world's seed")
    run.add_argument("--max-sim-s", type=float, metavar="S", help="override the simulated-time limit, s")
    viewer = run.add_mutually_exclusive_group()
    viewer.add_argument("--spawn", action="store_true", help="open a Rerun viewer and stream to it while the file is written")
    viewer.add_argument("--connect", metavar="ADDR",
                        help="stream to a running viewer at ADDR (HOST:PORT or rerun+http://HOST:PORT/proxy) while the file is written")
    run.set_defaults(handler=cmd_run)

    validate = commands.add_parser("validate", help="check a world file and exit", description=cmd_validate.__doc__)
    validate.add_argument("world", metavar="WORLD")
    validate.set_defaults(handler=cmd_validate)

    tree = commands.add_parser("tree", help="print a task's behaviour tree (no simulator)", description=cmd_tree.__doc__)
    tree.add_argument("task", metavar="TASK", choices=sorted(TREE_FACTORIES), help=", ".join(sorted(TREE_FACTORIES)))
    tree.add_argument("--dot", action="store_true", help="print Graphviz dot instead of text")
    tree.set_defaults(handler=cmd_tree)

    worlds = commands.add_parser("worlds", help="list the shipped worlds")
    worlds.set_defaults(handler=cmd_worlds)


    coach = commands.add_parser(
        "coach", help="coach a skill by kinesthetic guiding in simulation and store its trajectory database",
        description=cmd_coach.__doc__,
    )
    coach.add_argument("skill", metavar="SKILL", choices=sorted([*SKILLS, "grasp", "push_left", "push_right"]),
                       help="; ".join(f"{k}: {v.description}" for k, v in sorted(SKILLS.items()))
                       + "; grasp: the reach task's 144 grasps, 72 from each side of the object (default world: worlds/reach_static.toml)"
                       + "; push_left, push_right: the exploration's pushes over a grid of object positions (default world: "
                       "worlds/explore.toml)")
    coach.add_argument("--world", metavar="W", default=str(Path("worlds") / "tabletop.toml"),
                       help="world file; [params.coach] sets the target grid and the coach's gains (default: worlds/tabletop.toml)")
    coach.add_argument("--out", metavar="PATH", help="recording path (default: recordings/coach_<skill>.rrd)")
    coach.add_argument("--store", metavar="DIR", help="experience store (default: recordings/experience)")
    coach.set_defaults(handler=cmd_coach)

    bench = commands.add_parser("bench", help="run a benchmark, print a table and write JSON")
    studies = bench_studies()
    bench.add_argument(
        "study", metavar="STUDY", choices=sorted(studies), help="; ".join(f"{k}: {v}" for k, v in sorted(studies.items()))
    )
    bench.add_argument("--json", metavar="PATH", type=Path, help="where to write the results (default: recordings/bench_<study>.json)")
    bench.set_defaults(handler=cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (WorldFileError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted: the recording was closed and verifies", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
