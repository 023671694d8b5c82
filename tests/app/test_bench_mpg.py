"""A quick smoke run of the `mpg` study with tiny sizes: every figure present and sane."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from app.bench.mpg import MPGStudy, format_report, run_mpg_benchmark


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    plots = tmp_path_factory.mktemp("plots")
    return run_mpg_benchmark(replace(MPGStudy.quick(), plots_dir=plots)), plots


def test_reports_the_issue_keys(figures):
    f, _ = figures
    for key in ("n_train", "n_test", "goal_error_mm_mean", "goal_error_mm_max", "mpg_query_us_median",
                "sklearn_predict_us_median", "rtg_query_us_median", "dmp_fit_ms", "dmp_rollout_ms", "dmp_rms_rad",
                "peer_dmp_fit_ms", "peer_dmp_rollout_ms", "peer_dmp_rms_rad", "error_vs_kernels"):
        assert key in f, key
    assert f["n_train"] == 18  # the quick study's 6 cm grid in the paper's 6 x 12 x 12 cm cuboid
    assert [row["n"] for row in f["error_vs_kernels"]] == [5, 27]
    for row in f["error_vs_kernels"]:
        assert set(row) >= {"n", "mpg_cart_mm", "rtg_cart_mm", "mpg_joint_rad", "rtg_joint_rad"}
    json.dumps(f)  # JSON-able as it is


def test_figures_are_sane(figures):
    f, _ = figures
    assert f["ik_max_error_m"] < 1e-9
    assert f["goal_error_mm_mean"] < 5.0  # 18 examples 6 cm apart (the full study: 75, 3 cm apart)
    assert f["sklearn_max_abs_difference"] < 1e-6
    assert f["dmp_rms_rad"] < 1e-4
    row = f["error_vs_kernels"][-1]
    assert row["mpg_cart_mm"] < 5 and row["rtg_cart_mm"] < 5
    assert "targets" in f and "met" in f["targets"]["goal_error_mm_mean"]
    assert "goal_error_mm_mean" in format_report(f)


def test_plots_are_written_when_matplotlib_is_there(figures):
    f, plots = figures
    pytest.importorskip("matplotlib")
    assert f["plots"]["available"] and len(list(plots.glob("*.png"))) == 3
