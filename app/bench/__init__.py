"""``xperience bench STUDY``: run a study, print a table, write JSON (atomically).

Speed and accuracy targets live here, not in unit tests: these machines are noisy, so a study
compares its candidates side by side in one run and reports the machine it ran on.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import Any, Callable

from rich.console import Console
from rich.table import Table

from app.bench.carry import per_path_table, run_carry_benchmark
from app.bench.hypotheses import run_hypotheses_benchmark
from app.bench.mpg import format_report, run_mpg_benchmark
from app.bench.reach import run_reach_benchmark
from app.bench.recognition import run_recognition_benchmark
from app.bench.sim import run_sim_benchmark
from app.storage import write_json_atomic
from app.world import WORLDS_DIR


def _sim_study() -> dict[str, Any]:
    return run_sim_benchmark(WORLDS_DIR / "tabletop.toml")


def _hypotheses_study() -> dict[str, Any]:
    return run_hypotheses_benchmark(record=Path("recordings") / "bench_hypotheses.rrd")


def _mpg_study() -> dict[str, Any]:
    console = Console(stderr=True)
    figures = run_mpg_benchmark(progress=lambda message: console.log(message))
    print(format_report(figures), flush=True)
    return figures


def _carry_study() -> dict[str, Any]:
    console = Console(stderr=True)
    figures = run_carry_benchmark(WORLDS_DIR / "carry_bar.toml", progress=lambda message: console.log(message))
    Console(width=120).print(per_path_table(figures))
    return figures


def _reach_study() -> dict[str, Any]:
    console = Console(stderr=True)
    return run_reach_benchmark(WORLDS_DIR / "reach_perturbed.toml", progress=lambda message: console.log(message))


def _recognition_study() -> dict[str, Any]:
    console = Console(stderr=True)
    # XPERIENCE_RECOGNITION_SIZE="pushed,presegmented,scenes,learn_pushes,views[,unknown_scenes]" shrinks the study;
    # XPERIENCE_RECOGNITION_WORKERS=n runs its test scenes in n processes (the timed learning runs stay alone)
    size = [int(v) for v in os.environ.get("XPERIENCE_RECOGNITION_SIZE", "15,25,3,8,18,2").split(",")]
    return run_recognition_benchmark(n_pushed=size[0], n_presegmented=size[1], scenes=size[2], learn_pushes=size[3],
                                     views=size[4], unknown_scenes=size[5] if len(size) > 5 else 2, store_root=os.environ.get("XPERIENCE_RECOGNITION_STORE"),
                                     workers=int(os.environ.get("XPERIENCE_RECOGNITION_WORKERS", "1")),
                                     progress=lambda message: console.log(message))


STUDIES: dict[str, tuple[str, Callable[[], dict[str, Any]]]] = {
    "reach": ("reach and grasp under perturbation: 20 randomised episodes (push onset, direction, size; object position; "
              "moving objects)", _reach_study),
    "recognition": (
        "Schiebener et al. Table II: vocabulary, 40-object database (15 learned by pushing, 25 presegmented), "
        "recognition in clutter after 0, 1, 2, 3, 5 pushes; learning time",
        _recognition_study,
    ),
    "sim": ("physics + control with both arms under torque control and five objects; stereo capture", _sim_study),
    "carry": ("cooperative carrying over 11 partner paths, follower and predictive robot on each", _carry_study),
    "hypotheses": (
        "object hypotheses (RANSAC planes + X-means, Gaussian-image cylinders) in 20 cluttered scenes: Table I and timings",
        _hypotheses_study,
    ),
    "mpg": (
        "Forte et al. Sec. 3.1 on the iiwa: 75 minimum-jerk reaches; MPG vs RTG goal/trajectory/L1OCV errors against N; "
        "query times vs RTG and scikit-learn; DMP vs movement_primitives",
        _mpg_study,
    ),
}


def run_benchmark(study: str, json_path: Path | None = None) -> int:
    """Run ``study``, print its figures as a table and write them to ``json_path``."""
    description, function = STUDIES[study]
    console = Console()
    console.print(f"[bold]bench {study}[/bold]: {description}")
    started = time.perf_counter()
    figures = function()
    result = {
        "study": study,
        "figures": figures,
        "wall_s": round(time.perf_counter() - started, 2),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "processor": platform.machine()},
    }
    table = Table("figure", "value")
    for key, value in figures.items():
        if isinstance(value, (list, dict)) and len(str(value)) > 120:
            continue  # long nested results (e.g. per-N rows) are in the JSON
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
    path = json_path if json_path is not None else Path("recordings") / f"bench_{study}.json"
    write_json_atomic(path, result)
    console.print(f"wrote {path}")
    return 0
