"""``xperience bench mpg``: the simulation study of Forte et al. Sec. 3.1 on our right iiwa arm.

75 minimum-jerk reaches (zero velocity and acceleration at both ends) from the home hand position
to the points of a 3 cm grid filling a 6 x 12 x 12 cm cuboid in front of the robot, converted to
joint space by the damped-least-squares IK of :mod:`skills.motion.ik` on the double-precision URDF
kinematics; tested on the 1 cm grid inside the cuboid, training points excluded. Reported side by
side in one run:

- goal error (Fig. 2): ``|| FK(g(q)) - q ||`` over every test query, mean and max, mm;
- trajectory error (Fig. 3 c, d; Eqs. 17-18) of MPG and RTG against the ideal minimum-jerk reach,
  Cartesian (mm) and joint (rad), for N = 3..40 kernels, and the DMP encoding error alone;
- L1OCV scores (Fig. 5) of MPG and RTG against N;
- time per query of MPG and RTG against N (Fig. 3 b);
- MPG's query time against scikit-learn's ``GaussianProcessRegressor.predict`` on the same data and
  hyperparameters (144 examples on a 4 x 6 x 6 grid, 7 DOF, 27 kernels);
- our DMP's fit and rollout time and error against dfki's ``movement_primitives`` on the same
  7-DOF, 2000-sample trajectory (optional: reported as unavailable when it is not installed);
- the query selection rows (:mod:`app.bench.queries`): the 75 reaches' candidate query (the
  target, the home hand, a random draw, the session clock of a shuffled visiting order), MPG
  indexed by the hand choice (the target), by the automatically chosen signals and by the full
  candidate vector, with the goal and trajectory errors on the test reaches (``bench select``
  does the same for the reach and grasp coaches' layouts with a wider candidate query).

PNG plots go to ``recordings/bench/`` (matplotlib, the ``bench`` extra; skipped without it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from app.bench.queries import TABLE_HEADER, HeldOut, compare, format_rows
from app.params import Params
from app.sim.urdf_model import RECOMMENDED_HOME_RIGHT, ROBOT_URDF
from behaviours.signals import OBJECT_POSITION_QUERY, SignalSources, candidate_signals
from skills.motion.dmp import DMP, fit_dmp
from skills.motion.generalize import MPG, TrajectoryDatabase, choose_n_kernels, l1ocv
from skills.motion.ik import solve_paths
from skills.motion.kinematics import SerialChain, UrdfKinematics
from skills.motion.lwr import RTG
from skills.motion.minimum_jerk import minimum_jerk, sample_times
from skills.motion.select import mpg_score, select_query


@dataclass(frozen=True)
class MPGStudy:
    """The study's set-up. Defaults are the paper's (Sec. 3.1) where it gives them."""

    cuboid_offset_m: tuple[float, float, float] = (0.10, 0.06, -0.10)  # cuboid centre minus home hand position
    cuboid_extent_m: tuple[float, float, float] = (0.06, 0.12, 0.12)  # the paper's 6 x 12 x 12 cm
    train_spacing_m: float = 0.03  # the paper's 3 cm grid: 3 x 5 x 5 = 75 reaches
    test_spacing_m: float = 0.01  # the paper's 1 cm test grid
    rate_hz: float = 500.0  # the paper's sampling rate
    duration_base_s: float = 3.0  # reach duration = base + per_m * distance (3.5-4.2 s: ~2000 samples)
    duration_per_m: float = 5.0
    kernel_counts: tuple[int, ...] = tuple(range(3, 41))  # Fig. 3: N = 3..40
    trajectory_tests: int = 60  # test queries (seeded sample of the 1 cm grid) for trajectory errors
    cartesian_stride: int = 4  # Cartesian errors on every 4th sample (125 Hz): FK is the costly part
    rtg_timing_queries: int = 10
    mpg_timing_queries: int = 200
    timing_repeats: int = 3
    speed_grid: tuple[int, int, int] = (4, 6, 6)  # 144 examples for the query-time comparison
    peer_samples: int = 2000  # the DMP comparison trajectory: 7 DOF, 2000 samples
    seed: int = 0
    demo_period_s: float = 8.0  # session clock advance per reach (the query selection's irrelevant clock)
    plots_dir: Path | None = Path("recordings") / "bench"
    params: Params = field(default_factory=Params)

    @classmethod
    def quick(cls) -> "MPGStudy":
        """A tiny version for smoke tests (seconds): a 6 cm training grid (18 reaches), 100 Hz, short reaches."""
        params = Params()
        params = params.model_copy(update={"lwr": params.lwr.model_copy(update={"radius": 0.13, "n_phase_samples": 100}),
                                           "gp": params.gp.model_copy(update={"n_restarts": 1})})
        return cls(kernel_counts=(5, 27), trajectory_tests=3, rtg_timing_queries=2, mpg_timing_queries=10, timing_repeats=2,
                   speed_grid=(2, 2, 3), duration_base_s=0.5, duration_per_m=2.0, rate_hz=100.0, peer_samples=300,
                   train_spacing_m=0.06, test_spacing_m=0.03, cartesian_stride=2, params=params)


def grid(centre: NDArray[np.float64], extent: tuple[float, float, float], spacing: float) -> NDArray[np.float64]:
    """Points (n, 3) of a regular grid with ``spacing`` filling the cuboid ``centre +- extent/2`` (corners included)."""
    axes = [np.linspace(-e / 2, e / 2, int(round(e / spacing)) + 1) for e in extent]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return centre + mesh


def grid_counts(centre: NDArray[np.float64], counts: tuple[int, int, int], spacing: float) -> NDArray[np.float64]:
    extent = tuple((c - 1) * spacing for c in counts)
    return grid(centre, extent, spacing)  # type: ignore[arg-type]


class Reaches:
    """Ideal minimum-jerk reaches from the home hand position and their IK joint trajectories."""

    def __init__(self, study: MPGStudy) -> None:
        self.study = study
        kinematics = UrdfKinematics(ROBOT_URDF)
        self.chain = SerialChain(kinematics, "right_palm")
        self.q_home = np.array(RECOMMENDED_HOME_RIGHT)
        self.p_home = self.chain.position(self.q_home)
        self.dt = 1.0 / study.rate_hz

    def duration(self, target: NDArray[np.float64]) -> float:
        return self.study.duration_base_s + self.study.duration_per_m * float(np.linalg.norm(target - self.p_home))

    def cartesian(self, target: NDArray[np.float64]) -> NDArray[np.float64]:
        t = sample_times(self.duration(target), self.study.rate_hz)
        return minimum_jerk(self.p_home, target, t)[0]

    def joint_paths(self, targets: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], float]:
        """Cartesian (T_i, 3) and joint (T_i, 7) trajectories per target, and the worst IK error, m."""
        paths = [self.cartesian(p) for p in targets]
        longest = max(len(p) for p in paths)
        padded = np.stack([np.vstack([p, np.repeat(p[-1:], longest - len(p), axis=0)]) for p in paths])
        joints, worst = solve_paths(self.chain, padded, self.q_home, self.study.params.ik)
        return paths, [joints[i, : len(p)] for i, p in enumerate(paths)], worst


def _median_us(function: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e6)


def _trajectory_errors(rollout_joints: NDArray[np.float64], ideal_joints: NDArray[np.float64], ideal_xyz: NDArray[np.float64],
                       chain: SerialChain, stride: int = 1) -> tuple[float, float]:
    """Eq. (17): mean Cartesian (m) and joint (rad) distance between a generalised and the ideal trajectory."""
    n = len(ideal_joints)
    q = rollout_joints[:n]
    cart = float(np.linalg.norm(chain.position(q[::stride]) - ideal_xyz[::stride], axis=1).mean())
    joint = float(np.linalg.norm(q - ideal_joints, axis=1).mean())
    return cart, joint


def _peer_comparison(samples: int, rate_hz: float, n_kernels: int, seed: int, params: Params) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    t = np.arange(samples) / rate_hz
    y, _, _ = minimum_jerk(rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7), t)
    dmp_params = params.dmp.model_copy(update={"n_kernels": n_kernels})
    fits, rolls = [], []
    for _ in range(5):
        start = time.perf_counter()
        dmp = fit_dmp(t, y, params=dmp_params)
        fits.append(time.perf_counter() - start)
        start = time.perf_counter()
        _, ours, _, _ = dmp.rollout(1.0 / rate_hz, t[-1])
        rolls.append(time.perf_counter() - start)
    result: dict[str, Any] = {
        "dmp_fit_ms": float(np.median(fits) * 1e3),
        "dmp_rollout_ms": float(np.median(rolls) * 1e3),
        "dmp_rms_rad": float(np.sqrt(np.mean((ours - y) ** 2))),
        "peer_dmp_library": "movement_primitives",
    }
    try:
        from movement_primitives.dmp import DMP as PeerDMP
    except Exception as error:  # not installed (the `bench` extra) or broken: report, do not fail
        result.update(peer_dmp_fit_ms=None, peer_dmp_rollout_ms=None, peer_dmp_rms_rad=None,
                      peer_dmp_available=False, peer_dmp_error=f"{type(error).__name__}: {error}")
        return result
    fits, rolls = [], []
    for _ in range(3):
        peer = PeerDMP(n_dims=7, execution_time=float(t[-1]), dt=1.0 / rate_hz, n_weights_per_dim=n_kernels)
        start = time.perf_counter()
        peer.imitate(t, y)
        fits.append(time.perf_counter() - start)
        peer.configure(start_y=y[0], goal_y=y[-1])
        start = time.perf_counter()
        _, theirs = peer.open_loop()
        rolls.append(time.perf_counter() - start)
    n = min(len(theirs), len(y))
    result.update(
        peer_dmp_fit_ms=float(np.median(fits) * 1e3),
        peer_dmp_rollout_ms=float(np.median(rolls) * 1e3),
        peer_dmp_rms_rad=float(np.sqrt(np.mean((theirs[:n] - y[:n]) ** 2))),
        # Its RK4 rollout runs one sample ahead of the demonstration (FACTS): the error re-aligned.
        peer_dmp_rms_rad_shifted=float(np.sqrt(np.mean((theirs[: n - 1] - y[1:n]) ** 2))),
        peer_dmp_available=True,
    )
    return result


def _speed_comparison(study: MPGStudy, reaches: Reaches, centre: NDArray[np.float64]) -> dict[str, Any]:
    """MPG query time vs scikit-learn's predict on a 144-example, 7-DOF, 27-kernel database."""
    targets = grid_counts(centre, study.speed_grid, study.train_spacing_m)
    _, joints, _ = reaches.joint_paths(targets)
    dmp_params = study.params.dmp
    dmps = [fit_dmp(np.arange(len(j)) * reaches.dt, j, params=dmp_params) for j in joints]
    model = MPG(TrajectoryDatabase.from_dmps(targets, dmps), study.params.gp)
    rng = np.random.default_rng(study.seed + 1)
    low, high = targets.min(axis=0), targets.max(axis=0)
    queries = rng.uniform(low, high, (study.mpg_timing_queries, 3))
    for q in queries[:5]:
        model.query_outputs(q)  # warm-up
    ours = [_median_us(lambda q=q: model.query_outputs(q), study.timing_repeats) for q in queries]
    ours_dmp = [_median_us(lambda q=q: model.query(q), study.timing_repeats) for q in queries]
    result: dict[str, Any] = {
        "speed_n_examples": int(len(targets)),
        "speed_n_outputs": int(model.database.outputs().shape[1]),
        "mpg_query_us_median": float(np.median(ours)),
        "mpg_query_dmp_us_median": float(np.median(ours_dmp)),
    }

    h = model.gp.hyper
    kernel = ConstantKernel(h.signal_variance, "fixed") * RBF(h.length_scales, "fixed")
    sk = GaussianProcessRegressor(kernel, alpha=h.noise_variance + model.gp.params.jitter, optimizer=None, normalize_y=True)
    sk.fit(targets, model.database.outputs())
    mean_sk = sk.predict(queries[:5])
    mean_ours = np.stack([model.query_outputs(q)[0] for q in queries[:5]])
    theirs = [_median_us(lambda q=q: sk.predict(q[None]), study.timing_repeats) for q in queries[: max(5, len(queries) // 4)]]
    result["sklearn_predict_us_median"] = float(np.median(theirs))
    result["sklearn_max_abs_difference"] = float(np.abs(mean_sk - mean_ours).max())
    result["mpg_speedup_vs_sklearn"] = result["sklearn_predict_us_median"] / result["mpg_query_us_median"]
    return result


def _query_selection(study: MPGStudy, reaches: Reaches, train: NDArray[np.float64], train_q: list[NDArray[np.float64]], dmps: list[DMP],
                     test: NDArray[np.float64], test_q: list[NDArray[np.float64]], test_xyz: list[NDArray[np.float64]]) -> dict[str, Any]:
    """Hand-chosen, automatically chosen and full candidate queries of the study's reaches, on its test reaches."""
    rng = np.random.default_rng([study.seed, 2])
    visit = rng.permutation(len(train))  # the reaches' shuffled visiting order sets the session clock
    period = study.demo_period_s

    def sources(targets: NDArray[np.float64], clocks: NDArray[np.float64]) -> list[SignalSources]:
        return [SignalSources(t, hand_start=reaches.p_home, clock_s=float(c), draw=float(rng.uniform())) for t, c in zip(targets, clocks)]

    params = study.params
    candidates = candidate_signals(sources(train, visit * period), params.signals)
    held = HeldOut(candidate_signals(sources(test, (len(train) + np.arange(len(test))) * period), params.signals, candidates.names),
                   test, test_q, test_xyz, np.repeat(reaches.q_home[None], len(test), axis=0))
    database = TrajectoryDatabase.from_dmps(candidates.values, dmps)
    score, name = mpg_score(params.query_selection, database, train_q, reaches.dt, reaches.chain.position)
    selection = select_query(candidates, database.outputs(), params.query_selection, params.gp, score, name)
    return compare(candidates, dmps, held, OBJECT_POSITION_QUERY, selection, ("random_draw", "session_clock"),
                   reaches.chain.position, reaches.dt, params.gp, study.cartesian_stride)


def run_mpg_benchmark(study: MPGStudy | None = None, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the study; returns the figures (see the module docstring and the issue's JSON keys)."""
    study = study if study is not None else MPGStudy()
    say = progress if progress is not None else (lambda message: None)
    reaches = Reaches(study)
    centre = reaches.p_home + np.asarray(study.cuboid_offset_m)
    train = grid(centre, study.cuboid_extent_m, study.train_spacing_m)
    test_all = grid(centre, study.cuboid_extent_m, study.test_spacing_m)
    is_train = np.min(np.linalg.norm(test_all[:, None] - train[None], axis=2), axis=1) < study.test_spacing_m / 10
    test = test_all[~is_train]
    rng = np.random.default_rng(study.seed)
    subset = test[np.sort(rng.choice(len(test), size=min(study.trajectory_tests, len(test)), replace=False))]

    say(f"IK of {len(train)} training and {len(subset)} test reaches")
    started = time.perf_counter()
    train_xyz, train_q, ik_train = reaches.joint_paths(train)
    test_xyz, test_q, ik_test = reaches.joint_paths(subset)
    ik_s = time.perf_counter() - started
    dt = reaches.dt
    chain = reaches.chain

    stride = study.cartesian_stride

    def to_task(q: NDArray[np.float64]) -> NDArray[np.float64]:
        return chain.position(q)

    rows: list[dict[str, Any]] = []
    goal_errors_by_n: dict[int, NDArray[np.float64]] = {}
    default_n = study.params.dmp.n_kernels
    default_dmps: list[DMP] | None = None
    for n in study.kernel_counts:
        say(f"N = {n} kernels")
        dmp_params = study.params.dmp.model_copy(update={"n_kernels": n})
        dmps = [fit_dmp(np.arange(len(q)) * dt, q, params=dmp_params) for q in train_q]
        database = TrajectoryDatabase.from_dmps(train, dmps)
        if n == default_n or default_dmps is None:
            default_dmps = dmps  # the query selection rows use params.dmp's N (else the first N studied)
        model = MPG(database, study.params.gp)
        rtg = RTG(train, train_q, dt, study.params.lwr, dmp_params)
        # goal error over every test query: FK of the generalised goal against the query
        outputs, _ = model.gp.predict(test)
        goals = outputs[:, n * 7 : n * 7 + 7]
        goal_errors = np.linalg.norm(chain.position(goals) - test, axis=1)
        goal_errors_by_n[int(n)] = goal_errors
        # encoding error alone: the training DMPs against their own ideal reaches
        enc = [_trajectory_errors(d.rollout(dt, (len(q) - 1) * dt)[1], q, xyz, chain, stride)
               for d, q, xyz in zip(dmps, train_q, train_xyz)]
        mpg_err, rtg_err = [], []
        for q_ideal, xyz_ideal, target in zip(test_q, test_xyz, subset):
            duration = (len(q_ideal) - 1) * dt
            mpg_dmp = model.query(target, reaches.q_home).dmp
            mpg_err.append(_trajectory_errors(mpg_dmp.rollout(dt, duration)[1], q_ideal, xyz_ideal, chain, stride))
            rtg_dmp = rtg.query(target, reaches.q_home)
            rtg_err.append(_trajectory_errors(rtg_dmp.rollout(dt, duration)[1], q_ideal, xyz_ideal, chain, stride))
        mpg_cv = l1ocv(model, train_q, dt, to_task, train_xyz, stride)
        rtg_cv_cart, rtg_cv_joint = [], []
        for i, (q_demo, xyz_demo) in enumerate(zip(train_q, train_xyz)):
            try:
                dmp = rtg.query(train[i], q_demo[0], exclude=i)
            except ValueError:
                continue  # too few neighbours once this example is out
            c, j = _trajectory_errors(dmp.rollout(dt, (len(q_demo) - 1) * dt)[1], q_demo, xyz_demo, chain, stride)
            rtg_cv_cart.append(c)
            rtg_cv_joint.append(j)
        # MPG and RTG timed interleaved, query by query, so that both see the same machine load.
        mpg_times, rtg_times = [], []
        for q in subset[: study.rtg_timing_queries]:
            mpg_times.append(_median_us(lambda q=q: model.query(q, reaches.q_home), study.timing_repeats))
            rtg_times.append(_median_us(lambda q=q: rtg.query(q, reaches.q_home), study.timing_repeats))
        mpg_us, rtg_us = float(np.median(mpg_times)), float(np.median(rtg_times))
        rows.append({
            "n": int(n),
            "mpg_cart_mm": 1e3 * float(np.mean([e[0] for e in mpg_err])),
            "rtg_cart_mm": 1e3 * float(np.mean([e[0] for e in rtg_err])),
            "dmp_cart_mm": 1e3 * float(np.mean([e[0] for e in enc])),
            "mpg_joint_rad": float(np.mean([e[1] for e in mpg_err])),
            "rtg_joint_rad": float(np.mean([e[1] for e in rtg_err])),
            "dmp_joint_rad": float(np.mean([e[1] for e in enc])),
            "goal_error_mm_mean": 1e3 * float(goal_errors.mean()),
            "l1ocv_mpg_cart_mm": 1e3 * mpg_cv["task"],
            "l1ocv_mpg_joint_rad": mpg_cv["joint"],
            "l1ocv_rtg_cart_mm": 1e3 * float(np.mean(rtg_cv_cart)) if rtg_cv_cart else None,
            "l1ocv_rtg_joint_rad": float(np.mean(rtg_cv_joint)) if rtg_cv_joint else None,
            "mpg_query_us": mpg_us,
            "rtg_query_us": rtg_us,
            "gp_length_scales_m": [float(v) for v in model.gp.hyper.length_scales],
        })
    say("speed: MPG against scikit-learn on 144 examples")
    speed = _speed_comparison(study, reaches, centre)
    say("query selection: hand-chosen, automatically chosen and full candidate queries")
    selection_rows = _query_selection(study, reaches, train, train_q, default_dmps, subset, test_q, test_xyz)
    say("DMP against movement_primitives")
    peer = _peer_comparison(study.peer_samples, study.rate_hz, default_n, study.seed, study.params)
    default_row = next((r for r in rows if r["n"] == default_n), rows[-1])  # the headline figures use params.dmp's N
    goal_errors_default = goal_errors_by_n[default_row["n"]]
    figures: dict[str, Any] = {
        "n_train": int(len(train)),
        "n_test": int(len(test)),
        "n_trajectory_tests": int(len(subset)),
        "dof": 7,
        "n_kernels": int(default_row["n"]),
        "goal_error_mm_mean": 1e3 * float(goal_errors_default.mean()),
        "goal_error_mm_max": 1e3 * float(goal_errors_default.max()),
        "ik_max_error_m": max(ik_train, ik_test),
        "ik_s": ik_s,
        **speed,
        "rtg_query_us_median": default_row["rtg_query_us"],
        "mpg_query_us_median_75": default_row["mpg_query_us"],
        "mpg_speedup_vs_rtg": default_row["rtg_query_us"] / default_row["mpg_query_us"],
        **peer,
        "n_kernels_by_l1ocv": choose_n_kernels([r["n"] for r in rows], [r["l1ocv_mpg_cart_mm"] for r in rows]),
        "error_vs_kernels": rows,
        "query_selection": selection_rows,
    }
    figures["targets"] = _targets(figures)
    if study.plots_dir is not None:
        figures["plots"] = _plots(figures, rows, goal_errors_default, test, train, study.plots_dir)
    return figures


def _targets(f: dict[str, Any]) -> dict[str, Any]:
    """The issue's targets with the measured value beside each, and whether it is met."""
    def entry(measured: Any, target: str, met: bool | None) -> dict[str, Any]:
        return {"measured": measured, "target": target, "met": met}

    peer_ok = None
    if f.get("peer_dmp_available"):
        peer_ok = (f["dmp_fit_ms"] + f["dmp_rollout_ms"] < f["peer_dmp_fit_ms"] + f["peer_dmp_rollout_ms"]
                   and f["dmp_rms_rad"] <= f["peer_dmp_rms_rad"])
    return {
        "goal_error_mm_mean": entry(f["goal_error_mm_mean"], "<= 0.8 mm (the paper's)", f["goal_error_mm_mean"] <= 0.8),
        "mpg_query_us_median": entry(f["mpg_query_us_median"], "<= 50 us (7 DOF, 27 kernels, >= 144 examples)",
                                     f["mpg_query_us_median"] <= 50.0 and f["speed_n_examples"] >= 144),
        "mpg_speedup_vs_sklearn": entry(f["mpg_speedup_vs_sklearn"], ">= 4x", f["mpg_speedup_vs_sklearn"] >= 4.0),
        "mpg_speedup_vs_rtg": entry(f["mpg_speedup_vs_rtg"], ">= 100x", f["mpg_speedup_vs_rtg"] >= 100.0),
        "dmp_vs_movement_primitives": entry(
            None if not f.get("peer_dmp_available") else
            f"{f['dmp_fit_ms'] + f['dmp_rollout_ms']:.1f} ms vs {f['peer_dmp_fit_ms'] + f['peer_dmp_rollout_ms']:.1f} ms; "
            f"rms {f['dmp_rms_rad']:.2e} vs {f['peer_dmp_rms_rad']:.2e} rad",
            "fit + rollout faster at equal or lower error", peer_ok),
        **({} if "query_selection" not in f else {
            "query_selection_drops_irrelevant": entry(f["query_selection"]["selection"]["chosen"], "no random_draw, session_clock",
                                                      f["query_selection"]["irrelevant_dropped"]),
            "query_selection_auto_vs_hand": entry(f["query_selection"]["auto_vs_hand_goal_ratio"], "auto goal error <= hand's (+5%)",
                                                  f["query_selection"]["auto_matches_or_beats_hand"])}),
    }


def _plots(figures: dict[str, Any], rows: list[dict[str, Any]], goal_errors: NDArray[np.float64], test: NDArray[np.float64],
           train: NDArray[np.float64], folder: Path) -> dict[str, Any]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception as error:
        return {"available": False, "error": f"matplotlib not installed ({type(error).__name__}); install the 'bench' extra"}
    folder.mkdir(parents=True, exist_ok=True)
    n = [r["n"] for r in rows]
    written = []

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    axes[0].plot(n, [r["mpg_query_us"] / 1e3 for r in rows], "g-o", ms=3, label="MPG")
    axes[0].plot(n, [r["rtg_query_us"] / 1e3 for r in rows], "r-o", ms=3, label="RTG")
    axes[0].set(title="b) time per query", xlabel="kernels N", ylabel="ms", yscale="log")
    axes[1].plot(n, [r["dmp_cart_mm"] for r in rows], "b-", label="DMP encoding")
    axes[1].plot(n, [r["mpg_cart_mm"] for r in rows], "g-", label="MPG")
    axes[1].plot(n, [r["rtg_cart_mm"] for r in rows], "r-", label="RTG")
    axes[1].set(title="c) Cartesian error vs ideal", xlabel="kernels N", ylabel="mm", yscale="log")
    axes[2].plot(n, [r["dmp_joint_rad"] for r in rows], "b-", label="DMP encoding")
    axes[2].plot(n, [r["mpg_joint_rad"] for r in rows], "g-", label="MPG")
    axes[2].plot(n, [r["rtg_joint_rad"] for r in rows], "r-", label="RTG")
    axes[2].set(title="d) joint error vs ideal", xlabel="kernels N", ylabel="rad", yscale="log")
    for ax in axes:
        ax.legend()
        ax.grid(alpha=0.3)
    fig.suptitle(f"MPG vs RTG on the iiwa arm: {figures['n_train']} reaches, {figures['n_trajectory_tests']} test reaches")
    fig.tight_layout()
    path = folder / "mpg_fig3.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(str(path))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    axes[0].plot(n, [r["l1ocv_mpg_cart_mm"] for r in rows], "g-", label="MPG")
    axes[0].plot(n, [r["l1ocv_rtg_cart_mm"] for r in rows], "r-", label="RTG")
    axes[0].set(title="L1OCV score, Cartesian", xlabel="kernels N", ylabel="mm", yscale="log")
    axes[1].plot(n, [r["l1ocv_mpg_joint_rad"] for r in rows], "g-", label="MPG")
    axes[1].plot(n, [r["l1ocv_rtg_joint_rad"] for r in rows], "r-", label="RTG")
    axes[1].set(title="L1OCV score, joint", xlabel="kernels N", ylabel="rad", yscale="log")
    for ax in axes:
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = folder / "mpg_l1ocv.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(str(path))

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    scatter = ax.scatter(*(1e2 * test.T), c=1e3 * goal_errors, cmap="viridis", s=6)
    ax.scatter(*(1e2 * train.T), c="k", marker="*", s=25, label="training queries")
    fig.colorbar(scatter, label="goal error, mm", shrink=0.7)
    ax.set(title=f"goal error (mean {figures['goal_error_mm_mean']:.3f} mm)", xlabel="x, cm", ylabel="y, cm", zlabel="z, cm")
    ax.legend()
    fig.tight_layout()
    path = folder / "mpg_goal_error.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(str(path))
    return {"available": True, "files": written}


def format_report(figures: dict[str, Any]) -> str:
    """The error-vs-kernels table and the targets as plain text (stdout)."""
    lines = ["  N  mpg_cart_mm  rtg_cart_mm  dmp_cart_mm  mpg_joint_rad  rtg_joint_rad  goal_mm  L1OCV_mpg_mm  L1OCV_rtg_mm"
             "  mpg_us   rtg_us"]
    for r in figures["error_vs_kernels"]:
        rtg_cv = r["l1ocv_rtg_cart_mm"]
        lines.append(
            f"{r['n']:3d}  {r['mpg_cart_mm']:11.4f}  {r['rtg_cart_mm']:11.4f}  {r['dmp_cart_mm']:11.4f}  {r['mpg_joint_rad']:13.2e}"
            f"  {r['rtg_joint_rad']:13.2e}  {r['goal_error_mm_mean']:7.4f}  {r['l1ocv_mpg_cart_mm']:12.3f}  "
            f"{(rtg_cv if rtg_cv is not None else float('nan')):12.3f}  {r['mpg_query_us']:6.1f}  {r['rtg_query_us']:7.0f}"
        )
    if "query_selection" in figures:
        lines += ["", TABLE_HEADER] + format_rows("mpg", figures["query_selection"])
    lines.append("")
    lines.append("target                         measured                                      target                                  met")
    for name, t in figures["targets"].items():
        measured = t["measured"]
        text = f"{measured:.4g}" if isinstance(measured, float) else str(measured)
        lines.append(f"{name:<30} {text:<45} {t['target']:<40} {t['met']}")
    return "\n".join(lines)


def study_for_tests(**overrides: Any) -> MPGStudy:
    return replace(MPGStudy.quick(), **overrides)
