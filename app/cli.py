"""The ``xperience`` command line.

    xperience run WORLD [--out PATH] [--seed N] [--max-sim-s S] [--spawn | --connect ADDR]
    xperience validate WORLD
    xperience tree TASK [--dot]
    xperience worlds
    xperience bench STUDY [--json PATH] [study flags] [--workers N | --backend ray [--address ADDR]] [--resume]
    xperience sweep WORLD... [--seeds A:B] [--set KEY=V1,V2,...] [--workers N | --backend ray] [--json PATH]
    xperience coach SKILL [--world W] [--out PATH] [--store DIR]

Exit statuses (README, "Command line"): 0 success; 1 the task failed or timed out; 2 bad input (a
malformed world file, an out-of-range option, an output that is a folder, read-only or being
written by another run), found before anything was written; 3 the experience store or the disk
failed (a damaged store file, no space left): the recording and the store are left consistent;
130 interrupted (SIGINT) and 143 terminated (SIGTERM), the recording closed. Statuses 2 and 3 print
one ``error: ...`` line on standard error; an internal error keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path
from typing import Sequence

# Rerun's own log lines about a file it cannot write (disk full) would come before the command's one
# error line; the command reports the failure itself. Set before rerun is first imported.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")

import py_trees
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from app.bench.campaign import CampaignInterrupted
from app.bench.studies import STUDIES, add_campaign_arguments, backend_of, run_benchmark
from app.bench.sweep import RUN_KEYS, parse_seeds, parse_setting, run_sweep, write_csv
from app.coaching import run_coached
from app.coaching.grasp import coach_grasps, skill_names
from app.coaching.push import COACHED_SKILLS, coach_push
from app.coaching.reach import SKILLS, coach_skill
from app.experience import DEFAULT_ROOT, ExperienceStore
from app.storage import InputError, LockHeld, StorageError, write_json_atomic
from app.telemetry import LiveViewer
from app.telemetry.recorder import has_abandoned_streams
from app.telemetry.signals import TerminationRequested, install_termination_handler, restore_handlers
from app.world import load_world, shipped_worlds
from behaviours.trees import TREE_FACTORIES, TaskContext, create_tree

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_STORAGE = 0, 1, 2, 3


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
                             coach_progress=lambda line: console.print(line, highlight=False, soft_wrap=True), live=live)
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

        if args.skill in COACHED_SKILLS:  # the exploration's push and sweep skills (app.coaching.push)
            world = args.world if args.world != str(Path("worlds") / "tabletop.toml") else str(Path("worlds") / "explore.toml")
            loaded = load_world(world)
            store, names = ExperienceStore(args.store or loaded.params.push.skill_store), [args.skill]
        elif args.skill == "grasp":  # the left and right grasp libraries of the reach task (app.coaching.grasp)
            world = args.world if args.world != str(Path("worlds") / "tabletop.toml") else str(Path("worlds") / "reach_static.toml")
            loaded = load_world(world)
            if not loaded.objects:
                raise InputError(f"{world}: coaching grasps needs an object on the table (it is moved over the grid)")
            store = ExperienceStore(args.store or loaded.params.reach.store_dir)
            names = sorted(skill_names(loaded.params.reach.skill).values())
        else:
            world = args.world
            load_world(world)
            store, names = ExperienceStore(args.store or DEFAULT_ROOT), [args.skill]
        store.check_writable()  # before minutes of coaching, not after
        locks = [store.lock(name) for name in names]
        previous = install_termination_handler()  # SIGTERM: the recording closed, nothing half-stored
        try:
            for lock in locks:
                try:
                    lock.acquire()
                except LockHeld as held:
                    raise InputError(f"--store: process {held.holder or '?'} is coaching {lock.path.name} in {store.root}; "
                                     f"wait for it") from None
            if args.skill in COACHED_SKILLS:
                pushed = coach_push(args.skill, world, args.store, progress).summary
            elif args.skill == "grasp":
                g = coach_grasps(world, args.store, out=args.out, progress=progress)
            else:
                result = coach_skill(args.skill, world, args.out, args.store, progress)
        finally:
            restore_handlers(previous)
            for lock in locks:
                lock.release()
    if args.skill in COACHED_SKILLS:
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


EXIT_INTERRUPTED = 130
#: Figure columns the sweep's console table shows (the JSON and CSV hold them all).
SWEEP_TABLE_FIGURES = 6
#: Characters per line of the sweep's table when standard output is not a terminal.
SWEEP_TABLE_WIDTH = 200


def _interrupted(error: CampaignInterrupted) -> int:
    """130 after Ctrl-C, 143 after SIGTERM (128 + the signal), as for a run."""
    print(f"{'interrupted' if error.signum == signal.SIGINT else 'terminated'}: {error}", file=sys.stderr)
    return EXIT_INTERRUPTED if error.signum == signal.SIGINT else 128 + error.signum


def cmd_bench(args: argparse.Namespace) -> int:
    """Run a study: its figures as a table and as JSON (see each study's --help for its sizes)."""
    try:
        return run_benchmark(args.study, args)
    except CampaignInterrupted as error:
        return _interrupted(error)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run the grid WORLD x seeds x --set values as one campaign: a table of each run, JSON and CSV (exit 1 unless all succeed)."""
    seeds = parse_seeds(args.seeds)
    settings = [parse_setting(text) for text in args.set]
    backend = backend_of(args)
    console = _stderr_console()
    json_path = args.json if args.json is not None else Path("recordings") / "sweep.json"
    try:
        rows, document = run_sweep([Path(w) for w in args.worlds], seeds, settings, backend, args.record_dir,
                                   json_path.with_name(json_path.stem + ".partial.jsonl"), args.resume,
                                   progress=lambda line: console.log(line), coach_progress=lambda line: console.print(line))
    except CampaignInterrupted as error:
        return _interrupted(error)
    fixed = ["run", "status", *(k for k, _ in settings)]
    figures = [k for k in dict.fromkeys(k for row in rows for k in row)
               if k not in (*fixed, *RUN_KEYS, "world", "seed", "cpu_s", "sim_s", "wall_s", "ticks")
               and all(not isinstance(row.get(k), (dict, list)) for row in rows)][:SWEEP_TABLE_FIGURES]
    table = Table(*fixed, *figures, "cpu_s", title=f"sweep: {len(rows)} runs")
    for row in rows:
        table.add_row(*(_cell(row.get(k)) for k in (*fixed, *figures, "cpu_s")))
    Console(width=None if sys.stdout.isatty() else SWEEP_TABLE_WIDTH).print(table)
    write_json_atomic(json_path, document)
    csv_path = json_path.with_suffix(".csv")
    write_csv(csv_path, rows)
    print(f"wrote {json_path} and {csv_path}")
    return EXIT_OK if all(row["status"] == "SUCCESS" for row in rows) else EXIT_FAILED


def _cell(value) -> str:
    if value is None:
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def bench_studies() -> dict[str, str]:
    """Study name -> one-line description, without importing any study's heavy dependencies."""
    return {name: study.description for name, study in STUDIES.items()}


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
    coach.add_argument("skill", metavar="SKILL", choices=sorted([*SKILLS, "grasp", *COACHED_SKILLS]),
                       help="; ".join(f"{k}: {v.description}" for k, v in sorted(SKILLS.items()))
                       + "; grasp: the reach task's 144 grasps, 72 from each side of the object (default world: worlds/reach_static.toml)"
                       + "; push_left, push_right: the exploration's pushes over a grid of object positions; sweep_left, "
                       "sweep_right: its bring-back of objects outside that grid, towards the target point; push_tall_left, push_tall_right: "
                       "the low-contact push of tall objects (palm pitched back, fingers leading low); pull_left, pull_right: the "
                       "bring-back of objects far from the robot or far sideways (default world: worlds/explore.toml)")
    coach.add_argument("--world", metavar="W", default=str(Path("worlds") / "tabletop.toml"),
                       help="world file; [params.coach] sets the target grid and the coach's gains (default: worlds/tabletop.toml)")
    coach.add_argument("--out", metavar="PATH", help="recording path (default: recordings/coach_<skill>.rrd)")
    coach.add_argument("--store", metavar="DIR", help="experience store (default: recordings/experience)")
    coach.set_defaults(handler=cmd_coach)

    bench = commands.add_parser("bench", help="run a benchmark, print a table and write JSON", description=cmd_bench.__doc__)
    studies = bench.add_subparsers(dest="study", required=True, metavar="STUDY", parser_class=_Parser,
                                   help="the study (each has its own --help: its sizes and where it runs)")
    for name, study in sorted(STUDIES.items()):
        sub = studies.add_parser(name, help=study.description, description=study.description)
        sub.add_argument("--json", metavar="PATH", type=Path, help=f"where to write the results (default: recordings/bench_{name}.json)")
        study.add_arguments(sub)
        sub.set_defaults(handler=cmd_bench)

    sweep = commands.add_parser("sweep", help="run worlds x seeds x parameter values as one campaign; table, JSON and CSV",
                                description=cmd_sweep.__doc__)
    sweep.add_argument("worlds", metavar="WORLD", nargs="+", help="world files (worlds/*.toml)")
    sweep.add_argument("--seeds", metavar="A:B", help="seeds A to B-1 (or one seed N; default: each world's own)")
    sweep.add_argument("--set", metavar="KEY=V1,V2,...", action="append", default=[],
                       help="a world-file key and the values to sweep, e.g. params.reach.track_every_ticks=1,3 (repeatable: the grid "
                            "takes every combination)")
    sweep.add_argument("--json", metavar="PATH", type=Path, help="the results (default recordings/sweep.json; the CSV beside it)")
    add_campaign_arguments(sweep)
    sweep.set_defaults(handler=cmd_sweep)
    return parser


def _one_line(error: Exception) -> str:
    """An error's message on one line (a path or a parser's message may hold a newline)."""
    return " ".join(str(error).split())


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except InputError as error:
        print(f"error: {_one_line(error)}", file=sys.stderr)
        return EXIT_USAGE
    except StorageError as error:
        print(f"error: {_one_line(error)}", file=sys.stderr)
        if has_abandoned_streams():  # interpreter shutdown would wait forever for the dead recording writer
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(EXIT_STORAGE)
        return EXIT_STORAGE
    except KeyboardInterrupt:
        print("interrupted: the recording was closed and verifies", file=sys.stderr)
        return 130
    except TerminationRequested as stop:
        print("terminated: the recording was closed and verifies", file=sys.stderr)
        return int(stop.code)
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
