"""``xperience bench STUDY``: the study registry; run a study, print a table, write JSON (atomically).

Speed and accuracy targets live here, not in unit tests: these machines are noisy, so a study
compares its candidates side by side in one run and reports the machine it ran on.

Each study is a :class:`Study`: its description, its size flags (shown by ``xperience bench STUDY
--help``) and a function of the parsed options. The studies that run many independent worlds
(reach, recognition's test scenes, carry, explore) run them as one campaign (:mod:`app.bench.campaign`) on
``--workers N`` processes or ``--backend ray``; the timed studies (sim, mpg, hypotheses) and timed
phases (recognition's learning runs) run one task after another in this process, so that
parallelism never changes a timing figure. Every JSON records the backend, the worker count and the
package versions.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from rich.console import Console
from rich.table import Table

from app.bench.campaign import SERIAL, Backend, package_versions
from app.bench.carry import PATHS, per_path_table, run_carry_benchmark
from app.bench.explore import KINDS, SEED_RANGE, WORLDS, ExploreDistribution, print_tables, run_explore_benchmark
from app.bench.explore import SEED as EXPLORE_SEED
from app.bench.hypotheses import SCENES, run_hypotheses_benchmark
from app.bench.mpg import MPGStudy, format_report, run_mpg_benchmark
from app.bench.reach import EPISODES, SEED, run_reach_benchmark
from app.bench.recognition import (RecognitionStudy, parse_compare, rescore_study, run_only_scenes, run_recognition_benchmark, run_relearn,
                                   run_uniform_only, run_validation)
from app.bench.select import add_arguments as _select_arguments
from app.bench.select import run_from_args as _select_study
from app.bench.sim import run_sim_benchmark
from app.storage import InputError, write_json_atomic
from app.world import WORLDS_DIR

RECORDINGS = Path("recordings")
#: A reach episode sees at 30 Hz: its simulation and its render process are both busy the whole
#: episode, so two episodes on two cores would halve ``realtime_factor_with_vision``, which is a
#: claim about one robot keeping up with real time.
REACH_PROCESSES_PER_EPISODE = 2


def _log() -> Callable[[str], None]:
    console = Console(stderr=True)
    return lambda message: console.log(message)


def add_campaign_arguments(parser: argparse.ArgumentParser, record: bool = True, processes_per_run: int = 1) -> None:
    """``--workers``, ``--backend``, ``--address``, ``--resume`` (and ``--record-dir``): where a campaign runs.

    ``processes_per_run``: the busy processes one run keeps (see :class:`Backend`); the default worker
    count is the cores divided by it.
    """
    group = parser.add_argument_group("campaign (where the runs go)")
    default = Backend(processes_per_run=processes_per_run).local_workers()
    per_run = "" if processes_per_run == 1 else f" / {processes_per_run}, the processes an episode keeps busy (its simulation and its renderer)"
    group.add_argument("--workers", type=int, metavar="N", default=None,
                       help=f"processes on this machine (default: the number of cores{per_run}: {default} here); 1 runs in this process; "
                            "with --backend ray: actors (default: the cluster's CPUs)")
    parser.set_defaults(processes_per_run=processes_per_run)
    group.add_argument("--backend", choices=("local", "ray"), default="local",
                       help="local processes, or a Ray cluster (pip install -e '.[cluster]')")
    group.add_argument("--address", metavar="ADDR", default=None,
                       help="the Ray cluster's address, e.g. 10.0.0.1:6379 (default: $RAY_ADDRESS, else a local Ray)")
    group.add_argument("--resume", action="store_true",
                       help="reuse the finished runs of an interrupted campaign (its partial file beside the JSON)")
    if record:
        group.add_argument("--record-dir", type=Path, metavar="DIR", default=None,
                           help="write a Rerun recording of every run into DIR (default: none)")


def backend_of(args: argparse.Namespace) -> Backend:
    """The campaign backend the options ask for; InputError (exit 2) naming the option when one is out of range."""
    try:
        return Backend(args.backend, args.workers, args.address, args.processes_per_run)
    except ValueError as error:
        raise InputError(str(error)) from None


def partial_path(args: argparse.Namespace, study: str) -> Path:
    """Where a study keeps its finished runs while it runs: beside its JSON, ``<json>.partial/``."""
    json_path = args.json if args.json is not None else RECORDINGS / f"bench_{study}.json"
    return json_path.with_name(json_path.stem + ".partial")


@dataclass(frozen=True)
class Study:
    """A bench study: a one-line description, its flags, and its function of the parsed options."""

    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], dict[str, Any]]
    campaign: bool = True  # whether --workers / --backend apply (else it is timed and runs in this process)


def _sim_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=2.0, metavar="S", help="simulated seconds of the control-rate loop (default 2)")
    parser.add_argument("--captures", type=int, default=5, metavar="N", help="stereo captures per resolution (default 5)")


def _sim_study(args: argparse.Namespace) -> dict[str, Any]:
    return run_sim_benchmark(WORLDS_DIR / "tabletop.toml", seconds=args.seconds, captures=args.captures)


def _hypotheses_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenes", type=int, default=SCENES, metavar="N", help=f"generated scenes, seeds 0..N-1 (default {SCENES})")
    parser.add_argument("--record", type=Path, default=RECORDINGS / "bench_hypotheses.rrd", metavar="PATH",
                        help="recording of scene 0 with its hypotheses (default recordings/bench_hypotheses.rrd)")


def _hypotheses_study(args: argparse.Namespace) -> dict[str, Any]:
    return run_hypotheses_benchmark(scenes=args.scenes, record=args.record)


def _mpg_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="the smoke-test size (seconds): a 6 cm grid, 100 Hz, N = 5 and 27")


def _mpg_study(args: argparse.Namespace) -> dict[str, Any]:
    figures = run_mpg_benchmark(MPGStudy.quick() if args.quick else MPGStudy(), progress=_log())
    print(format_report(figures), flush=True)
    return figures


def _carry_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--paths", type=int, default=len(PATHS), metavar="N",
                        help=f"the first N of the partner's {len(PATHS)} paths (default all)")
    add_campaign_arguments(parser, record=False)


def _carry_study(args: argparse.Namespace) -> dict[str, Any]:
    if not 1 <= args.paths <= len(PATHS):
        raise InputError(f"--paths: expected 1..{len(PATHS)}, got {args.paths}")
    paths = dict(list(PATHS.items())[: args.paths])
    figures = run_carry_benchmark(WORLDS_DIR / "carry_bar.toml", paths, backend_of(args), partial_path(args, "carry") / "runs.jsonl",
                                  args.resume, progress=_log())
    Console(width=120).print(per_path_table(figures))
    return figures


def _reach_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=EPISODES, metavar="N", help=f"randomised episodes (default {EPISODES})")
    parser.add_argument("--seed", type=int, default=SEED, metavar="N", help=f"episode k draws from the generator of (seed, k) (default {SEED})")
    parser.add_argument("--world", type=Path, default=WORLDS_DIR / "reach_perturbed.toml", metavar="W",
                        help="the world the episodes vary (default worlds/reach_perturbed.toml)")
    parser.add_argument("--only", type=str, default=None, metavar="K[,K...]",
                        help="run just these episode indices (0-based; each the same world as in the whole study), e.g. --only 5,10")
    add_campaign_arguments(parser, processes_per_run=REACH_PROCESSES_PER_EPISODE)


def _reach_study(args: argparse.Namespace) -> dict[str, Any]:
    if args.episodes < 1:
        raise InputError(f"--episodes: expected a positive count, got {args.episodes}")
    only = None
    if args.only is not None:
        try:
            only = [int(k) for k in args.only.split(",")]
        except ValueError:
            raise InputError(f"--only: expected comma-separated episode indices, got {args.only!r}") from None
        if not only or min(only) < 0:
            raise InputError(f"--only: expected indices >= 0, got {args.only!r}")
    return run_reach_benchmark(args.world, args.episodes, args.seed, backend_of(args), args.record_dir,
                               partial_path(args, "reach") / "episodes.jsonl", args.resume, progress=_log(), only=only)


def _recognition_arguments(parser: argparse.ArgumentParser) -> None:
    d = RecognitionStudy()
    parser.add_argument("--objects", type=int, default=d.n_pushed, metavar="N", help=f"objects learned by pushing (default {d.n_pushed})")
    parser.add_argument("--presegmented", type=int, default=d.n_presegmented, metavar="N",
                        help=f"objects learned from presegmented views (default {d.n_presegmented})")
    parser.add_argument("--views", type=int, default=d.views, metavar="N", help=f"presegmented views per object (default {d.views})")
    parser.add_argument("--learn-pushes", type=int, default=d.learn_pushes, metavar="N",
                        help=f"pushes of each learning run (default {d.learn_pushes})")
    parser.add_argument("--learn-yaws", default=",".join(f"{y:g}" for y in d.learn_yaws_deg), metavar="LIST",
                        help="yaws (deg) the object stands at in its learning scenes, one scene per yaw, the learning pushes "
                             f"shared out over them, e.g. 0,90 (default {','.join(f'{y:g}' for y in d.learn_yaws_deg)})")
    parser.add_argument("--scenes", type=int, default=d.scenes, metavar="N", help=f"test scenes per learned object (default {d.scenes})")
    parser.add_argument("--pushes", type=int, default=d.pushes, metavar="N", help=f"pushes in a test scene (default {d.pushes})")
    parser.add_argument("--unknown-scenes", type=int, default=d.unknown_scenes, metavar="N",
                        help=f"test scenes per object the database lacks (default {d.unknown_scenes})")
    parser.add_argument("--world", type=Path, default=d.world, metavar="W", help="the world whose [params] the study uses "
                        "(default worlds/explore.toml)")
    parser.add_argument("--store", type=Path, default=None, metavar="DIR",
                        help="experience store: vocabulary, database, push skills (default: the world's params.push.skill_store)")
    parser.add_argument("--compare-workers", metavar="LIST", default=None,
                        help="run the test scenes again on each of these backends, one after another, and report each run's "
                             "wall time: e.g. 1,2 or 1,2,ray:2 (the parallel phase's speed-up, measured in one run)")
    parser.add_argument("--uniform", type=int, default=d.n_uniform, metavar="N",
                        help=f"uniformly coloured objects learned by pushing, reported apart (issue 18; default {d.n_uniform})")
    parser.add_argument("--uniform-only", action="store_true",
                        help="learn and test only the uniform objects, against the store's saved database with their views "
                             "added, and score the saved textured queries against both (no other learning, no Table II)")
    parser.add_argument("--only", metavar="LIST", default=None,
                        help="run only these test scenes (indices of figures.test_scene_queries, e.g. 4,19,42-44), drawn as in "
                             "the full study, against the store's saved database: no learning, no Table II (default: the full study)")
    parser.add_argument("--rescore", action="store_true",
                        help="no simulation: Table II again from the last full study's saved views and queries "
                             "(objects/recognition_queries.npz) with the world's current [params.bag_of_features]")
    parser.add_argument("--validation", action="store_true",
                        help="the validation scenes instead of the test scenes (drawn alike from other seeds, other unknown "
                             "objects; --scenes and --unknown-scenes per object) against the store's saved database; with "
                             "--rescore, their saved queries (objects/validation_queries.npz). Choose tunables on these")
    parser.add_argument("--relearn", action="store_true",
                        help="learn the pushed objects (--objects, --uniform) again into --store and score the saved test and "
                             "validation queries against the new views (no test scene runs: their pushes never depend on the "
                             "database); writes the new database and learned views, keeps the presegmented views and the queries; with "
                             "--validation only the validation queries are scored (choose on these; --rescore scores the test once)")
    add_campaign_arguments(parser, record=False)


def parse_yaws(text: str) -> tuple[float, ...]:
    """``--learn-yaws 0,90``: the learning scenes' yaws, deg (InputError naming the option when wrong)."""
    try:
        yaws = tuple(float(item) for item in text.split(",") if item.strip())
    except ValueError:
        raise InputError(f"--learn-yaws: expected degrees such as 0,90, got {text!r}") from None
    if not yaws:
        raise InputError(f"--learn-yaws: expected at least one yaw, got {text!r}")
    return yaws


def _recognition_study(args: argparse.Namespace) -> dict[str, Any]:
    sizes = {"--objects": args.objects, "--presegmented": args.presegmented, "--views": args.views, "--learn-pushes": args.learn_pushes,
             "--scenes": args.scenes, "--pushes": args.pushes}
    for flag, value in sizes.items():
        if value < 1:
            raise InputError(f"{flag}: expected a positive count, got {value}")
    if args.unknown_scenes < 0:
        raise InputError(f"--unknown-scenes: expected a count >= 0, got {args.unknown_scenes}")
    if args.uniform < 0 or (args.uniform_only and args.uniform < 1):
        raise InputError(f"--uniform: expected a count >= {1 if args.uniform_only else 0}, got {args.uniform}")
    if args.uniform_only and args.only is not None:
        raise InputError("--uniform-only and --only: choose one")
    study = RecognitionStudy(n_pushed=args.objects, n_presegmented=args.presegmented, views=args.views, learn_pushes=args.learn_pushes,
                             scenes=args.scenes, pushes=args.pushes, unknown_scenes=args.unknown_scenes, n_uniform=args.uniform,
                             world=args.world, store_root=args.store, learn_yaws_deg=parse_yaws(args.learn_yaws))
    if args.relearn and (args.rescore or args.uniform_only or args.only is not None):
        raise InputError("--relearn with --rescore, --uniform-only or --only: choose one")
    if args.relearn:
        return run_relearn(study, backend_of(args), progress=_log(), validation_only=args.validation)
    if args.rescore and (args.uniform_only or args.only is not None):
        raise InputError("--rescore with --uniform-only or --only: choose one")
    if args.validation and (args.uniform_only or args.only is not None):
        raise InputError("--validation with --uniform-only or --only: choose one")
    if args.rescore:
        return rescore_study(study, validation=args.validation)
    if args.validation:
        return run_validation(study, backend_of(args), progress=_log())
    if args.uniform_only:
        return run_uniform_only(study, backend_of(args), progress=_log())
    if args.only is not None:
        return run_only_scenes(study, args.only, backend_of(args), progress=_log())
    return run_recognition_benchmark(study, backend_of(args), parse_compare(args.compare_workers), partial_path(args, "recognition"),
                                     args.resume, progress=_log())


def _explore_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", type=int, default=WORLDS, metavar="N", help=f"generated worlds (default {WORLDS})")
    parser.add_argument("--seed", type=int, default=EXPLORE_SEED, metavar="N",
                        help=f"the distribution's base seed: world k has world seed N + k, all in [{SEED_RANGE[0]}, {SEED_RANGE[1]}) "
                             f"(default {EXPLORE_SEED})")
    parser.add_argument("--world", type=Path, default=WORLDS_DIR / "explore.toml", metavar="W",
                        help="the template world: its table, robot, run and [params] (default worlds/explore.toml)")
    parser.add_argument("--pushes", type=int, default=None, metavar="N",
                        help="verified pushes a world asks for (default: the template's params.explore.pushes)")
    parser.add_argument("--write-worlds", type=Path, default=None, metavar="DIR",
                        help="also write every generated world as DIR/explore_<k>.toml (re-run one with `xperience run`)")
    parser.add_argument("--plot", type=Path, default=None, metavar="PATH",
                        help="the PNG of the outcomes by object kind (default: beside the JSON, <json>_outcomes.png)")
    d = ExploreDistribution()
    parser.add_argument("--kinds", default=",".join(d.kinds), metavar="LIST",
                        help=f"object kinds, cycled over the worlds' targets (default {','.join(d.kinds)}; any of {','.join(KINDS)})")
    parser.add_argument("--neighbours", default=f"{d.neighbours[0]}:{d.neighbours[1]}", metavar="A:B",
                        help=f"neighbours per world, uniform in A..B (default {d.neighbours[0]}:{d.neighbours[1]})")
    add_campaign_arguments(parser)


def _explore_distribution(args: argparse.Namespace) -> ExploreDistribution:
    """The distribution with the options' kinds and neighbour counts; InputError naming the option when one is wrong."""
    kinds = tuple(k.strip() for k in args.kinds.split(",") if k.strip())
    unknown = [k for k in kinds if k not in KINDS]
    if not kinds or unknown:
        raise InputError(f"--kinds: expected some of {','.join(KINDS)}, got {args.kinds!r}")
    low, sep, high = args.neighbours.partition(":")
    try:
        counts = (int(low), int(high if sep else low))
    except ValueError:
        raise InputError(f"--neighbours: expected A:B (two counts), got {args.neighbours!r}") from None
    if not 0 <= counts[0] <= counts[1]:
        raise InputError(f"--neighbours: expected 0 <= A <= B, got {args.neighbours!r}")
    return ExploreDistribution(kinds=kinds, neighbours=counts)


def _explore_study(args: argparse.Namespace) -> dict[str, Any]:
    json_path = args.json if args.json is not None else RECORDINGS / "bench_explore.json"
    plot = args.plot if args.plot is not None else json_path.with_name(json_path.stem + "_outcomes.png")
    figures = run_explore_benchmark(args.world, args.worlds, args.seed, backend_of(args), args.record_dir,
                                    partial_path(args, "explore") / "worlds.jsonl", args.resume, args.pushes, args.write_worlds,
                                    plot, _explore_distribution(args), progress=_log())
    print_tables(figures, Console(width=160))
    return figures


STUDIES: dict[str, Study] = {
    "reach": Study("reach and grasp under perturbation: 40 randomised episodes (push onset, direction, size; object position; "
                   "moving objects)", _reach_arguments, _reach_study),
    "explore": Study("the exploratory loop on 40 generated worlds (boxes, books, cans, bottles, weakly textured objects; "
                     "0-6 neighbours; with and without a focus point): completion, failure reasons", _explore_arguments, _explore_study),
    "recognition": Study(
        "Schiebener et al. Table II: vocabulary, 40-object database (15 learned by pushing, 25 presegmented), "
        "recognition in clutter after 0, 1, 2, 3, 5 pushes; learning time", _recognition_arguments, _recognition_study),
    "sim": Study("physics + control with both arms under torque control and five objects; stereo capture", _sim_arguments, _sim_study,
                 campaign=False),
    "carry": Study("cooperative carrying over 11 partner paths: follower, predictive robot, and predictive robot "
                   "starting from a partner model learned on the other paths (held out)", _carry_arguments, _carry_study),
    "hypotheses": Study(
        "object hypotheses (RANSAC planes + X-means, Gaussian-image cylinders) in 20 cluttered scenes: Table I and timings",
        _hypotheses_arguments, _hypotheses_study, campaign=False),
    "mpg": Study(
        "Forte et al. Sec. 3.1 on the iiwa: 75 minimum-jerk reaches; MPG vs RTG goal/trajectory/L1OCV errors against N; "
        "query times vs RTG and scikit-learn; DMP vs movement_primitives", _mpg_arguments, _mpg_study, campaign=False),
    "select": Study(
        "choosing MPG's query (D4.1.1 Ch. 1 future work): reach, grasp and push goal/trajectory errors on held-out queries with the hand-chosen, "
        "the automatically chosen and the full candidate query", _select_arguments, _select_study, campaign=False),
}


def run_benchmark(study: str, args: argparse.Namespace) -> int:
    """Run ``study`` with the parsed options, print its figures as a table and write them to ``args.json``."""
    entry = STUDIES[study]
    backend = backend_of(args) if entry.campaign else SERIAL
    console = Console()
    console.print(f"[bold]bench {study}[/bold]: {entry.description}")
    started = time.perf_counter()
    figures = entry.run(args)
    result = {
        "study": study,
        "figures": figures,
        "wall_s": round(time.perf_counter() - started, 2),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
        "campaign": backend.describe(),
        "versions": package_versions(),
    }
    table = Table("figure", "value")
    for key, value in figures.items():
        if isinstance(value, (list, dict)) and len(str(value)) > 120:
            continue  # long nested results (e.g. per-N rows) are in the JSON
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    path = args.json if args.json is not None else RECORDINGS / f"bench_{study}.json"
    write_json_atomic(path, result)
    console.print(f"wrote {path}")
    return 0
