"""MPG: GP equal to scikit-learn, hyperparameter search, database save/load, L1OCV, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from skills.motion.dmp import DMPParams, fit_dmp
from skills.motion.generalize import MPG, GaussianProcess, GPHyperparameters, GPParams, TrajectoryDatabase, l1ocv
from skills.motion.minimum_jerk import minimum_jerk

DT = 1.0 / 100.0
DMP_PARAMS = DMPParams(n_kernels=12)


def _targets(n_per_axis: int = 3, spacing: float = 0.05) -> np.ndarray:
    axis = np.arange(n_per_axis) * spacing
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)


def _joint_goal(target: np.ndarray) -> np.ndarray:
    """A smooth, non-linear 'inverse kinematics' of a 3-D target into 4 joints."""
    x, y, z = target
    return np.array([np.sin(3 * x) + y, np.cos(2 * y) - z, x * z + 0.5 * y, np.tanh(x + y + z)])


def _database(targets: np.ndarray) -> tuple[TrajectoryDatabase, list[np.ndarray]]:
    start = np.zeros(4)
    demos, dmps = [], []
    for target in targets:
        duration = 1.0 + np.linalg.norm(target)
        t = np.arange(int(round(duration / DT)) + 1) * DT
        y, yd, ydd = minimum_jerk(start, _joint_goal(target), t)
        demos.append(y)
        dmps.append(fit_dmp(t, y, yd, ydd, DMP_PARAMS))
    return TrajectoryDatabase.from_dmps(targets, dmps), demos


@pytest.fixture(scope="module")
def trained():
    database, demos = _database(_targets())
    return MPG(database, GPParams(n_restarts=2, seed=1)), demos


def test_posterior_mean_and_std_equal_scikit_learn():
    rng = np.random.default_rng(0)
    queries = rng.uniform(0, 1, (40, 3))
    outputs = np.column_stack([np.sin(queries @ rng.normal(size=3)) for _ in range(6)]) + 0.01 * rng.normal(size=(40, 6))
    hyper = GPHyperparameters(np.array([0.4, 0.7, 0.5]), 1.7, 1e-3)
    ours = GaussianProcess(queries, outputs, GPParams(jitter=0.0), hyper)
    kernel = ConstantKernel(1.7, "fixed") * RBF([0.4, 0.7, 0.5], "fixed")
    theirs = GaussianProcessRegressor(kernel, alpha=1e-3, optimizer=None, normalize_y=True).fit(queries, outputs)
    test = rng.uniform(0, 1, (25, 3))
    mean, std = ours.predict(test)
    mean_sk, std_sk = theirs.predict(test, return_std=True)
    assert np.abs(mean - mean_sk).max() < 1e-8
    assert np.abs(std - std_sk).max() < 1e-8
    for q, m_sk, s_sk in zip(test, mean_sk, std_sk):  # the one-product real-time path agrees too
        m, s, _ = ours.predict_one(q)
        assert np.abs(m - m_sk).max() < 1e-8
        assert np.abs(s * ours.y_std - s_sk).max() < 1e-8


def test_hyperparameter_search_is_seeded_and_generalises(trained):
    model, _ = trained
    again = MPG(model.database, GPParams(n_restarts=2, seed=1))
    assert np.array_equal(again.gp.hyper.length_scales, model.gp.hyper.length_scales)
    test = np.array([[0.025, 0.075, 0.025], [0.075, 0.025, 0.05]])
    for q in test:
        answer = model.query(q)
        assert np.abs(answer.dmp.goal - _joint_goal(q)).max() < 5e-3
        assert answer.dmp.tau == pytest.approx(1.0 + np.linalg.norm(q), abs=5e-3)
        assert not answer.far
    assert model.query([3.0, 3.0, 3.0]).far  # far from every example


def test_database_save_load_round_trip(trained, tmp_path):
    model, _ = trained
    path = model.save(tmp_path / "reach", {"note": "test"})
    assert path.suffix == ".npz" and not list(tmp_path.glob("*.tmp"))
    loaded = MPG.load(path)
    assert loaded.config == {"note": "test"}
    for name in ("queries", "weights", "goals", "taus", "starts"):
        assert np.array_equal(getattr(loaded.database, name), getattr(model.database, name))
    q = np.array([0.03, 0.04, 0.05])
    assert np.array_equal(loaded.query_outputs(q)[0], model.query_outputs(q)[0])


def test_load_rejects_another_kind_of_file(trained, tmp_path):
    from skills.motion.generalize import load_npz, save_npz_atomic

    path = save_npz_atomic(tmp_path / "x.npz", {"format_version": 1, "kind": "other"}, a=np.zeros(2))
    with pytest.raises(ValueError, match="expected a 'mpg' file"):
        MPG.load(path)
    path = save_npz_atomic(tmp_path / "y.npz", {"format_version": 99, "kind": "mpg"}, a=np.zeros(2))
    with pytest.raises(ValueError, match="format_version 99"):
        load_npz(path, "mpg")


def test_l1ocv_score_is_small_for_smooth_data(trained):
    model, demos = trained
    scores = l1ocv(model, demos, DT, to_task=lambda y: y[:, :3])
    assert 0 < scores["joint"] < 0.05 and 0 < scores["task"] < 0.05


def test_bad_input_raises_value_error_naming_it(trained):
    model, _ = trained
    with pytest.raises(ValueError, match=r"query: expected shape \(3,\)"):
        model.query([0.1, 0.2])
    with pytest.raises(ValueError, match="query: contains NaN"):
        model.query([np.nan, 0.0, 0.0])
    db = model.database
    with pytest.raises(ValueError, match="mismatched kernel count"):
        TrajectoryDatabase(db.queries, db.weights[:, :5], db.goals, db.taus, db.starts, db.dmp_params)
    with pytest.raises(ValueError, match="queries: row 2 contains NaN"):
        bad = db.queries.copy()
        bad[2, 1] = np.nan
        TrajectoryDatabase(bad, db.weights, db.goals, db.taus, db.starts, db.dmp_params)
    t = np.arange(50) * DT
    y = minimum_jerk(np.zeros(4), np.ones(4), t)[0]
    with pytest.raises(ValueError, match=r"dmps\[1\]: mismatched kernel count"):
        TrajectoryDatabase.from_dmps(np.zeros((2, 3)), [fit_dmp(t, y, params=DMP_PARAMS), fit_dmp(t, y, params=DMPParams(n_kernels=8))])


def test_one_query_and_batched_variances_agree_and_stay_positive_at_the_data():
    # a long length scale and little noise: K is ill-conditioned, and k*^T K^-1 k* through an explicit
    # inverse cancelled to exactly 0 at most training points (std 0 where the noise says otherwise)
    rng = np.random.default_rng(3)
    queries = rng.uniform(0, 1, (144, 3))
    outputs = np.column_stack([np.sin(3 * queries[:, 0]) + queries[:, 1], queries[:, 2] ** 2])
    gp = GaussianProcess(queries, outputs, GPParams(), GPHyperparameters(np.full(3, 1.0), 1.0, 1e-8))
    probes = np.vstack((queries[:20], rng.uniform(-0.5, 1.5, (20, 3))))
    mean, std = gp.predict(probes)
    for q, m, s in zip(probes, mean, std / gp.y_std):
        m_one, s_one, _ = gp.predict_one(q)
        assert np.abs(m_one - m).max() < 1e-10
        assert abs(s_one - s[0]) < 1e-10
    at_data = np.array([gp.predict_one(q)[1] for q in queries[:20]])
    assert np.all(at_data > 0)
