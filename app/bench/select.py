"""``xperience bench select``: does MPG's automatically chosen query generalise as well as the coach's hand choice?

For the reach, grasp and push skills the study coaches, on the right iiwa arm's double-precision URDF
kinematics, the skill's demonstration layout (the reach coach's target grid, ``[params.coach]``;
the grasp coach's object grid, ``[params.grasp_coach]``, right-side approach with its bulge) as
minimum-jerk Cartesian paths turned into joint paths by the damped-least-squares IK, as
``bench mpg`` does, and records for every demonstration the wide candidate query of
:mod:`behaviours.signals`, measured through the same provider the trees use:

- grasp: a box of random footprint, height and yaw on a table whose height varies between sessions
  (tables of different heights), seen as noisy stereo points of its top and its robot-facing side;
  the object's position is their component-wise median (what the look pipeline reports), its yaw,
  height and width come from the points; 0..``max_neighbours`` other objects stand around it; the
  grasp point is ``palm_above_top_m`` above the box's true top centre;
- reach: the target measured with the hand marker's noise;
- push: the right arm's push of a box of random footprint, height and yaw (seen as for the grasp) standing
  at a point of the push coach's grid (``[params.push]`` ``grid_x_m`` x ``grid_lateral_m``, right of the
  target point) on a table of varying height: the coach's three waypoints (above the pre-push point,
  the pre-push point, the end; :func:`app.coaching.push.push_waypoints`) joined by minimum-jerk segments of
  ``approach_s``, ``descend_s`` and ``push_s``; the goal is the push's end;
- both: the hand's start (the home hand plus a settling jitter), the table height, a uniform random
  draw and the session clock (both irrelevant by construction).

The push's hand height follows the table (``hand_height_m`` above it), so its relevant signals are the
object's position and the table's height: the hand choice (the object's position, whose height is the
table's plus half the object's) carries the table only through that sum.

MPG is then fitted on the demonstrations three times: indexed by the hand choice (the object's
position, as in the seed), by the signals :func:`skills.motion.select.select_query` chooses (ARD
relevance confirmed by the leave-one-out trajectory error), and by the full candidate vector (every
signal that varies); each is tested on ``n_test`` held-out demonstrations drawn the same way at
random (positions anywhere in the grid's extent) for the goal error and the Cartesian trajectory
error against the ideal path (Eq. 17), as ``bench mpg`` measures them. The study is synthetic in
the way ``bench mpg`` is (no physics): coaching the full grasp library in simulation takes over an
hour here.

The coach visits its grid in a shuffled order, as the coaches do: visited row by row
(``--grid-order``), the session clock is a linear function of the grid index and hence of the
object's position over the training set, and nothing measured on the training set alone (the ARD
fit, the leave-one-out error) can tell it from the position; it then fails on held-out queries.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray
from rich.console import Console
from threadpoolctl import threadpool_limits

from app.bench.mpg import grid
from app.bench.queries import MATCH_TOLERANCE, TABLE_HEADER, HeldOut, compare, format_rows
from app.coaching.push import grid_positions, push_waypoints
from app.params import Params
from app.sim.urdf_model import RECOMMENDED_HOME_RIGHT, ROBOT_URDF
from behaviours.ports import ArmSide
from behaviours.signals import OBJECT_POSITION_QUERY, SignalSources, candidate_signals
from skills.motion.dmp import fit_dmp
from skills.motion.generalize import TrajectoryDatabase
from skills.motion.ik import solve_paths
from skills.motion.kinematics import SerialChain, UrdfKinematics
from skills.motion.minimum_jerk import minimum_jerk, sample_times
from skills.motion.select import mpg_score, select_query

SKILLS = ("reach", "grasp", "push")
#: The candidate signals that are irrelevant by construction: the chosen query must not contain them.
IRRELEVANT = ("random_draw", "session_clock")
#: Fewest demonstrations that give a leave-one-out error to select by.
MIN_DEMONSTRATIONS = 3


@dataclass(frozen=True)
class SelectStudy:
    """The study's set-up: the scene's variation and the sizes (``bench select --help`` lists the flags)."""

    skills: tuple[str, ...] = SKILLS
    n_test: int = 40  # held-out demonstrations per skill
    rate_hz: float = 100.0  # the demonstrations' sampling rate (the coach records 500 Hz: the same errors to 3 digits, 5x the rollout time)
    duration_base_s: float = 3.0  # reach duration = base + per_m * distance, as bench mpg
    duration_per_m: float = 5.0
    start_jitter_m: float = 0.01  # the home hand settles within this of its posture, per axis
    table_height_range_m: tuple[float, float] = (0.69, 0.75)  # tables of different heights between sessions
    object_height_range_m: tuple[float, float] = (0.06, 0.14)
    object_width_range_m: tuple[float, float] = (0.04, 0.07)
    object_aspect: float = 1.5  # footprint length / width: the yaw is defined modulo pi
    max_neighbours: int = 3
    neighbour_ring_m: tuple[float, float] = (0.1, 0.3)  # other objects stand this far from the grasped one
    point_noise_m: float = 0.0015  # stereo point noise (std per axis)
    points_per_face: int = 30
    marker_noise_m: float = 0.0005  # the reach coach's marker measurement noise (std per axis)
    demo_period_s: float = 8.0  # session clock advance per demonstration
    cartesian_stride: int = 4
    grid_scale: int = 1  # coach grids thinned by this factor per axis (quick runs)
    grid_order: bool = False  # visit the grid row by row (the clock then follows the layout: a confound) instead of shuffled
    seed: int = 0
    params: Params = field(default_factory=Params)

    @classmethod
    def quick(cls) -> "SelectStudy":
        """A small version for smoke tests: thinned grids, few test demonstrations, one GP restart."""
        params = Params()
        params = params.model_copy(update={"gp": params.gp.model_copy(update={"n_restarts": 1}),
                                           "query_selection": params.query_selection.model_copy(update={"subset_restarts": 0})})
        return cls(n_test=6, rate_hz=50.0, grid_scale=2, duration_base_s=1.0, duration_per_m=2.0, params=params)


@dataclass
class Demos:
    """One skill's demonstrations: sources per demonstration, Cartesian paths (T_i, 3), goals (3,)."""

    sources: list[SignalSources] = field(default_factory=list)
    paths: list[NDArray[np.float64]] = field(default_factory=list)
    targets: list[NDArray[np.float64]] = field(default_factory=list)


class Coach:
    """The right arm's kinematics and the paths a coach would guide it along."""

    def __init__(self, study: SelectStudy) -> None:
        self.study = study
        self.chain = SerialChain(UrdfKinematics(ROBOT_URDF), "right_palm")
        self.q_home = np.array(RECOMMENDED_HOME_RIGHT)
        self.p_home = self.chain.position(self.q_home)
        self.dt = 1.0 / study.rate_hz

    def path(self, start: NDArray[np.float64], target: NDArray[np.float64], bulge: NDArray[np.float64]) -> NDArray[np.float64]:
        """Minimum-jerk line start -> target plus ``bulge * 64 s^3 (1 - s)^3`` (the grasp coach's side approach), (T, 3)."""
        s = self.study
        t = sample_times(s.duration_base_s + s.duration_per_m * float(np.linalg.norm(target - start)), s.rate_hz)
        line = minimum_jerk(start, target, t)[0]
        u = (t / t[-1])[:, None]
        return line + bulge * 64.0 * u**3 * (1 - u) ** 3

    def joints(self, paths: list[NDArray[np.float64]]) -> tuple[list[NDArray[np.float64]], float]:
        """IK joint paths (T_i, 7) for Cartesian paths, and the worst IK error, m."""
        longest = max(len(p) for p in paths)
        padded = np.stack([np.vstack([p, np.repeat(p[-1:], longest - len(p), axis=0)]) for p in paths])
        joints, worst = solve_paths(self.chain, padded, self.q_home, self.study.params.ik)
        return [joints[i, : len(p)] for i, p in enumerate(paths)], worst


def box_points(centre_xy: NDArray[np.float64], table_z: float, height: float, width: float, aspect: float, yaw: float,
               n: int, noise: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Noisy stereo points (2n, 3) of a box's top and of its side facing the robot (-x), base frame, m."""
    length = width * aspect
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    top = np.column_stack([rng.uniform(-length / 2, length / 2, n), rng.uniform(-width / 2, width / 2, n)])
    top = np.column_stack([centre_xy + top @ rot.T, np.full(n, table_z + height)])
    # the side whose outward normal points most towards the robot (-x in the base frame)
    normals = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]) @ rot.T
    axis, sign = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))[int(np.argmin(normals[:, 0]))]
    half = np.array([length / 2, width / 2])
    local = np.empty((n, 2))
    local[:, axis] = sign * half[axis]
    local[:, 1 - axis] = rng.uniform(-half[1 - axis], half[1 - axis], n)
    side = np.column_stack([centre_xy + local @ rot.T, table_z + rng.uniform(0.0, height, n)])
    return np.vstack([top, side]) + rng.normal(0.0, noise, (2 * n, 3))


def _box_scene(s: SelectStudy, centre: NDArray[np.float64], rng: np.random.Generator
               ) -> tuple[float, float, NDArray[np.float64], list[NDArray[np.float64]]]:
    """A box of random footprint, height and yaw at ``centre`` (2,) on a table of random height, with 0..``max_neighbours``
    others around it: (table height m, box height m, its stereo points (2k, 3), the neighbours' centres)."""
    table = rng.uniform(*s.table_height_range_m)
    height, width, yaw = rng.uniform(*s.object_height_range_m), rng.uniform(*s.object_width_range_m), rng.uniform(-np.pi, np.pi)
    points = box_points(centre, table, height, width, s.object_aspect, yaw, s.points_per_face, s.point_noise_m, rng)
    angles = rng.uniform(-np.pi, np.pi, rng.integers(0, s.max_neighbours + 1))
    others = [np.array([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), table + height / 2])
              for a, r in zip(angles, rng.uniform(*s.neighbour_ring_m, len(angles)))]
    return table, height, points, others


def _start(coach: Coach, rng: np.random.Generator) -> NDArray[np.float64]:
    return coach.p_home + rng.uniform(-coach.study.start_jitter_m, coach.study.start_jitter_m, 3)


def _grasp_demos(coach: Coach, xy: NDArray[np.float64], rng: np.random.Generator, clock0: float) -> Demos:
    """Grasp demonstrations (right-side approach) for object positions (n, 2)."""
    s, gc = coach.study, coach.study.params.grasp_coach
    bulge = np.array([0.0, -gc.right_lateral_m, gc.up_m])
    demos = Demos()
    for i, centre in enumerate(xy):
        table, height, points, others = _box_scene(s, centre, rng)
        start = _start(coach, rng)
        target = np.array([centre[0], centre[1], table + height + gc.palm_above_top_m])
        demos.sources.append(SignalSources(np.median(points, axis=0), points, others, start, table, clock0 + i * s.demo_period_s,
                                           float(rng.uniform())))
        demos.paths.append(coach.path(start, target, bulge))
        demos.targets.append(target)
    return demos


def _segments(waypoints: NDArray[np.float64], durations: tuple[float, ...], rate_hz: float) -> NDArray[np.float64]:
    """Minimum-jerk segments through ``waypoints`` (k, 3) taking ``durations`` (k - 1) s each, sampled at ``rate_hz``: (T, 3)."""
    parts = [waypoints[:1]]
    for a, b, duration in zip(waypoints[:-1], waypoints[1:], durations):
        parts.append(minimum_jerk(a, b, sample_times(duration, rate_hz))[0][1:])
    return np.vstack(parts)


def _push_demos(coach: Coach, xy: NDArray[np.float64], rng: np.random.Generator, clock0: float) -> Demos:
    """The right arm's push demonstrations for object positions (n, 2): the push coach's waypoints from the hand's start."""
    s, push = coach.study, coach.study.params.push
    demos = Demos()
    for i, centre in enumerate(xy):
        table, _, points, others = _box_scene(s, centre, rng)
        start = _start(coach, rng)
        waypoints = np.vstack([start, push_waypoints(centre, ArmSide.RIGHT, table, push)])
        demos.sources.append(SignalSources(np.median(points, axis=0), points, others, start, table, clock0 + i * s.demo_period_s,
                                           float(rng.uniform())))
        demos.paths.append(_segments(waypoints, (push.approach_s, push.descend_s, push.push_s), s.rate_hz))
        demos.targets.append(waypoints[-1])
    return demos


def _reach_demos(coach: Coach, targets: NDArray[np.float64], rng: np.random.Generator, clock0: float) -> Demos:
    """Reach demonstrations to targets (n, 3): the object is the point the coach showed, measured by the hand marker."""
    s = coach.study
    demos = Demos()
    for i, target in enumerate(targets):
        start = _start(coach, rng)
        measured = target + rng.normal(0.0, s.marker_noise_m, 3)
        demos.sources.append(SignalSources(measured, hand_start=start, table_height_m=rng.uniform(*s.table_height_range_m),
                                           clock_s=clock0 + i * s.demo_period_s, draw=float(rng.uniform())))
        demos.paths.append(coach.path(start, target, np.zeros(3)))
        demos.targets.append(target)
    return demos


def _layouts(coach: Coach, skill: str, rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Training layout (the coach's grid, thinned by ``grid_scale``) and ``n_test`` held-out positions in its extent."""
    s, params = coach.study, coach.study.params
    if skill == "push":
        train = grid_positions(ArmSide.RIGHT, params.push)[:: s.grid_scale]
        lo, hi = train.min(axis=0), train.max(axis=0)
    elif skill == "grasp":
        gc = params.grasp_coach
        axes = [np.linspace(c - e / 2, c + e / 2, max(1, (k - 1) // s.grid_scale + 1)) for c, e, k in zip(gc.centre_m, gc.extent_m, (gc.nx, gc.ny))]
        train = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
        lo, hi = np.array(gc.centre_m) - np.array(gc.extent_m) / 2, np.array(gc.centre_m) + np.array(gc.extent_m) / 2
    else:
        c = params.coach
        centre = coach.p_home + np.array(c.target_offset_m)
        train = grid(centre, c.target_extent_m, c.target_spacing_m * s.grid_scale)
        lo, hi = centre - np.array(c.target_extent_m) / 2, centre + np.array(c.target_extent_m) / 2
    return train, rng.uniform(lo, hi, (s.n_test, len(lo)))


def run_skill(study: SelectStudy, skill: str, say: Callable[[str], None]) -> dict[str, Any]:
    """Coach one skill's demonstrations and held-out tests, select its query, compare the three choices."""
    coach = Coach(study)
    rng = np.random.default_rng([study.seed, SKILLS.index(skill)])
    train_layout, test_layout = _layouts(coach, skill, rng)
    if len(train_layout) < MIN_DEMONSTRATIONS:
        raise ValueError(f"--grid-scale: {study.grid_scale} thins the {skill} grid to {len(train_layout)} demonstrations; "
                         f"the selection needs at least {MIN_DEMONSTRATIONS}")
    if not study.grid_order:
        train_layout = train_layout[rng.permutation(len(train_layout))]  # as the coaches visit their grids (shuffled)
    make = {"grasp": _grasp_demos, "push": _push_demos, "reach": _reach_demos}[skill]
    train = make(coach, train_layout, rng, 0.0)
    test = make(coach, test_layout, rng, len(train_layout) * study.demo_period_s)  # after the coaching session
    say(f"{skill}: IK of {len(train.paths)} demonstrations and {len(test.paths)} held-out ones")
    started = time.perf_counter()
    joints, worst = coach.joints(train.paths + test.paths)
    ik_s = time.perf_counter() - started
    train_q, test_q = joints[: len(train.paths)], joints[len(train.paths) :]
    params = study.params
    dmps = [fit_dmp(np.arange(len(q)) * coach.dt, q, params=params.dmp) for q in train_q]
    candidates = candidate_signals(train.sources, params.signals)
    test_candidates = candidate_signals(test.sources, params.signals, candidates.names)
    say(f"{skill}: selecting among {len(candidates.names)} candidate signals")
    started = time.perf_counter()
    database = TrajectoryDatabase.from_dmps(candidates.values, dmps)
    score, name = mpg_score(params.query_selection, database, train_q, coach.dt, coach.chain.position)
    selection = select_query(candidates, database.outputs(), params.query_selection, params.gp, score, name)
    select_s = time.perf_counter() - started
    say(f"{skill}: {selection.summary()}")
    held_out = HeldOut(test_candidates, np.array(test.targets), test_q, [coach.chain.position(q) for q in test_q],
                       np.array([q[0] for q in test_q]))
    result = compare(candidates, dmps, held_out, OBJECT_POSITION_QUERY, selection, IRRELEVANT, coach.chain.position, coach.dt,
                     params.gp, study.cartesian_stride)
    result.update(skill=skill, n_train=len(train.paths), n_test=len(test.paths), candidates=candidates.describe(),
                  ik_max_error_m=worst, ik_s=ik_s, select_s=select_s)
    return result


def run_select_benchmark(study: SelectStudy | None = None, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the study for each skill; the figures (per skill: rows hand / auto / full, the selection, the checks)."""
    study = study if study is not None else SelectStudy()
    say = progress if progress is not None else (lambda message: None)
    unknown = [s for s in study.skills if s not in SKILLS]
    if unknown:
        raise ValueError(f"skills: unknown {unknown}; expected some of {', '.join(SKILLS)}")
    started = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):  # small matrices: BLAS threads cost more than they save here
        skills = {skill: run_skill(study, skill, say) for skill in study.skills}
    figures: dict[str, Any] = {
        "skills": skills,
        "study": {"n_test": study.n_test, "rate_hz": study.rate_hz, "grid_scale": study.grid_scale, "seed": study.seed,
                  "table_height_range_m": list(study.table_height_range_m),
                  "object_height_range_m": list(study.object_height_range_m)},
        "wall_s": time.perf_counter() - started,
    }
    figures["targets"] = {
        f"{skill}_{name}": entry for skill, r in skills.items() for name, entry in (
            ("irrelevant_dropped", {"measured": r["selection"]["chosen"], "target": f"no {', '.join(IRRELEVANT)}",
                                    "met": r["irrelevant_dropped"]}),
            ("auto_vs_hand", {"measured": round(r["auto_vs_hand_goal_ratio"], 4),
                              "target": f"auto goal error <= hand's (+{MATCH_TOLERANCE:.0%})", "met": r["auto_matches_or_beats_hand"]}))
    }
    return figures


def format_report(figures: dict[str, Any]) -> str:
    """The hand / auto / full table per skill, the relevance ranking and the targets, as plain text."""
    lines = [TABLE_HEADER]
    for skill, r in figures["skills"].items():
        lines += format_rows(skill, r)
    lines.append("")
    for skill, r in figures["skills"].items():
        ranked = sorted(r["selection"]["relevance"].items(), key=lambda kv: -kv[1])
        lines.append(f"{skill} relevance: " + ", ".join(f"{n} {v:.3f}" for n, v in ranked if v > 0)
                     + (f"; constant: {', '.join(r['selection']['constant'])}" if r["selection"]["constant"] else ""))
        lines.append(f"{skill} subsets tried: " + "; ".join(f"{t['stage'][0]} [{', '.join(t['names'])}] {1e3 * t['loo_error']:.3f} mm"
                                                       for t in r["selection"]["trials"]))
    lines.append("")
    for name, t in figures["targets"].items():
        lines.append(f"{name:<28} {str(t['measured']):<60} {t['target']:<36} {t['met']}")
    return "\n".join(lines)


def study_for_tests(**overrides: Any) -> SelectStudy:
    return replace(SelectStudy.quick(), **overrides)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``bench select``'s size flags."""
    d = SelectStudy()
    parser.add_argument("--skills", default=",".join(d.skills), metavar="LIST", help=f"skills to study (default {','.join(d.skills)})")
    parser.add_argument("--tests", type=int, default=d.n_test, metavar="N", help=f"held-out demonstrations per skill (default {d.n_test})")
    parser.add_argument("--rate", type=float, default=d.rate_hz, metavar="HZ", help=f"demonstrations' sampling rate (default {d.rate_hz:g})")
    parser.add_argument("--grid-scale", type=int, default=d.grid_scale, metavar="K",
                        help="thin the coaches' grids by K per axis (default 1: the coaches' own grids, 27 reaches and 72 grasps)")
    parser.add_argument("--seed", type=int, default=d.seed, metavar="N", help=f"seeds the scenes (default {d.seed})")
    parser.add_argument("--grid-order", action="store_true",
                        help="visit the grids row by row instead of shuffled (shows the session clock confounded with the layout)")
    parser.add_argument("--quick", action="store_true", help="the smoke-test size (about a minute)")


def run_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """Run the study the flags ask for; print its table; the figures."""
    skills = tuple(s for s in args.skills.split(",") if s)
    for flag, value in (("--tests", args.tests), ("--grid-scale", args.grid_scale)):
        if value < 1:
            raise ValueError(f"{flag}: expected a positive count, got {value}")
    if args.rate <= 0:
        raise ValueError(f"--rate: expected a positive rate, got {args.rate}")
    base = SelectStudy.quick() if args.quick else SelectStudy(n_test=args.tests, rate_hz=args.rate, grid_scale=args.grid_scale)
    study = replace(base, skills=skills, seed=args.seed, grid_order=args.grid_order)
    console = Console(stderr=True)
    figures = run_select_benchmark(study, progress=lambda message: console.log(message))
    print(format_report(figures), flush=True)
    return figures
