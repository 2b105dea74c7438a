"""`gmfloc tricyclist`: the smoke study, its outputs, reproducibility, failures, bad input."""

from __future__ import annotations

import functools
import json
import math
import re

import numpy as np
import pytest

import gmfloc.studies.tricyclist as tri
from gmfloc.cli.main import main
from gmfloc.models.tricyclist import N_STEPS
from gmfloc.studies.montecarlo import run_seed, run_study

SMOKE = ["--particles", "300", "--runs", "3", "--seed", "5", "--no-progress"]
FILES = {"results.json", "table.md", "rmse.png", "nees.png"}


def _study(out, *extra):
    rc = main(["tricyclist", "--filters", "gmf,ekf", *SMOKE, "--out", str(out), *extra])
    assert rc == 0
    return json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """The smoke study with one worker and with two (same seed)."""
    base = tmp_path_factory.mktemp("smoke")
    return {w: (base / f"w{w}", _study(base / f"w{w}", "--workers", str(w))) for w in (1, 2)}


def _all_finite(obj):
    if isinstance(obj, dict):
        return all(_all_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_all_finite(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


def test_smoke_writes_the_four_files_with_the_json_shape(smoke):
    out, report = smoke[2]
    assert {p.name for p in out.iterdir()} == FILES
    for png in ("rmse.png", "nees.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert {"config", "filters", "rmse_m"} <= set(report)
    assert list(report["filters"]) == ["gmf", "ekf"] == list(report["rmse_m"])
    for m in report["filters"].values():
        assert set(m) == set(tri.FILTER_METRICS)
        assert all(isinstance(v, float) and math.isfinite(v) for v in m.values())
    for values in report["rmse_m"].values():
        assert len(values) == N_STEPS + 1
    assert _all_finite(report["filters"]) and _all_finite(report["rmse_m"])
    c = report["config"]
    assert (c["particles"], c["runs"], c["seed"], c["workers"]) == (300, 3, 5, 2)
    assert c["filters"] == ["gmf", "ekf"] and c["backend"] == "processes"
    for key in ("options", "gmfloc_version", "python_version", "numpy_version",
                "machine_cpu_count", "command"):
        assert key in c
    assert report["n_runs_ok"] == 3 and report["failed_runs"] == []
    assert report["filters"]["gmf"]["mean_mixtures"] == 300.0
    assert report["filters"]["ekf"]["mean_mixtures"] == 1.0
    f = report["filters"]["gmf"]
    assert f["terminal_rmse_m"] == report["rmse_m"]["gmf"][-1]
    assert f["armse_m"] == pytest.approx(np.mean(report["rmse_m"]["gmf"]))
    assert f["time_per_step_s"] == pytest.approx(f["time_per_run_s"] / N_STEPS)
    table = (out / "table.md").read_text()
    assert "| gmf" in table and "terminal RMSE (m)" in table
    assert "gmfloc tricyclist --filters gmf,ekf --particles 300" in table


def test_workers_do_not_change_the_errors(smoke):
    (_, r1), (_, r2) = smoke[1], smoke[2]
    assert r1["config"]["backend"] == "serial"
    assert r1["rmse_m"] == r2["rmse_m"]
    for name in r1["filters"]:
        for key in ("terminal_rmse_m", "armse_m", "mean_mixtures", "nees_exceed_frac"):
            assert r1["filters"][name][key] == r2["filters"][name][key]


def test_table_and_json_on_stdout(tmp_path, capsys):
    rc = main(["tricyclist", "--filters", "pf,ekf", *SMOKE, "--workers", "1",
               "--out", str(tmp_path / "a")])
    assert rc == 0
    table, footnote = capsys.readouterr().out.strip().split("\n\n")
    lines = table.splitlines()
    assert lines[0].startswith("| filter") and len(lines) == 4
    assert len({len(line) for line in lines}) == 1  # aligned columns
    assert "NEES>99.99%¹" in lines[0] and "median (IQR)" in lines[0]
    assert footnote.startswith("¹ the share of (run, step) pairs whose NEES exceeds")
    assert re.search(r"\| +\d+\.\d{3} \(\d+\.\d{3}\) \|", lines[2])
    rc = main(["tricyclist", "--filters", "pf,ekf", *SMOKE, "--workers", "1", "--json",
               "--out", str(tmp_path / "b")])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    written = json.loads((tmp_path / "b" / "results.json").read_text())
    assert printed["rmse_m"] == written["rmse_m"] and list(printed["filters"]) == ["pf", "ekf"]


def test_a_run_re_run_alone_reproduces_its_errors():
    run_fn = functools.partial(
        tri.tricyclist_run, filters=("pf", "ekf"), n_particles=300,
        options=tri.resolve_options(["pf", "ekf"]),
    )
    study = run_study(run_fn, 3, master_seed=11, workers=2, progress=False)
    alone = run_fn(1, run_seed(11, 1))
    for name in ("pf", "ekf"):
        for key in ("pos_err", "nees", "n_components"):
            np.testing.assert_array_equal(alone["filters"][name][key],
                                          study.results[1]["filters"][name][key])
    # a filter's randomness does not depend on the other filters run
    pf_only = tri.tricyclist_run(1, run_seed(11, 1), ("pf",), 300, tri.resolve_options(["pf"]))
    np.testing.assert_array_equal(pf_only["filters"]["pf"]["pos_err"],
                                  alone["filters"]["pf"]["pos_err"])
    # the runs differ from one another
    assert not np.array_equal(study.results[0]["filters"]["ekf"]["pos_err"],
                              study.results[1]["filters"]["ekf"]["pos_err"])
    e = alone["filters"]["ekf"]
    assert e["pos_err"].shape == e["nees"].shape == e["n_components"].shape == (N_STEPS + 1,)


def test_nees_solve():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 7, 7))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(7)
    e = rng.standard_normal((4, 7))
    ref = [ei @ np.linalg.solve(Pi, ei) for ei, Pi in zip(e, P, strict=True)]
    P[2] = 0.0  # singular
    P[3, 0, 0] = np.nan
    got = tri.nees(e, P)
    np.testing.assert_allclose(got[:2], ref[:2], rtol=1e-10)
    assert np.isnan(got[2]) and np.isnan(got[3])


_REAL_RUN = tri.tricyclist_run


def _failing_in_run_1(run_index, seed_seq, **kw):
    if run_index == 1:
        raise FloatingPointError("filter diverged")
    return _REAL_RUN(run_index, seed_seq, **kw)


def test_a_failing_run_is_reported_with_its_seed(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tri, "tricyclist_run", _failing_in_run_1)
    out = tmp_path / "res"
    rc = main(["tricyclist", "--filters", "pf,ekf", *SMOKE, "--workers", "1", "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["gmfloc: run 1 failed (seed: SeedSequence(5, spawn_key=(1,))): "
                   "FloatingPointError: filter diverged"]
    report = json.loads((out / "results.json").read_text())
    assert report["n_runs_ok"] == 2
    assert report["failed_runs"] == [{"run": 1, "seed": {"entropy": 5, "spawn_key": [1]},
                                      "error": "FloatingPointError: filter diverged"}]
    assert len(report["rmse_m"]["pf"]) == N_STEPS + 1
    assert "run 1" in (out / "table.md").read_text()


def _always_failing(run_index, seed_seq, **kw):
    raise RuntimeError("no")


def test_all_runs_failing_exits_1_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(tri, "tricyclist_run", _always_failing)
    out = tmp_path / "res"
    rc = main(["tricyclist", "--filters", "ekf", *SMOKE, "--workers", "1", "--out", str(out)])
    assert rc == 1
    assert len(capsys.readouterr().err.strip().splitlines()) == 3 + 1
    assert not out.exists()


def test_dask_scheduler_gives_the_local_results(smoke, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        report = _study(tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    assert report["config"]["backend"] == "dask"
    assert report["rmse_m"] == smoke[1][1]["rmse_m"]


@pytest.mark.parametrize(
    "args",
    [
        ["--filters", "gmf,nope"],
        ["--filters", ","],
        ["--filters", "gmf,gmf"],
        ["--particles", "0"],
        ["--particles", "-5"],
        ["--particles", "many"],
        ["--runs", "0"],
        ["--runs", "-1"],
        ["--workers", "0"],
        ["--seed", "-3"],
        ["--option", "gmf.mi_bound"],
        ["--option", "gmfmi_bound=project"],
        ["--option", "gmf.no_such_key=1"],
        ["--option", "gmf.mi_bound=sideways"],
        ["--option", "pf.ess_threshold=0.5"],  # pf not among the filters
        ["--bogus"],
        ["--scheduler", "tcp://127.0.0.1:9"],
    ],
)
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, tmp_path, capsys):
    out = tmp_path / "res"
    base = ["tricyclist", "--filters", "gmf,ekf", "--particles", "50", "--runs", "1",
            "--workers", "1", "--no-progress", "--out", str(out)]
    rc = main(base + args)
    assert rc == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gmfloc: error: "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert not out.exists()


def test_no_command_and_help(capsys):
    assert main([]) == 2
    assert capsys.readouterr().err.startswith("gmfloc: error:")
    assert main(["tricyclist", "--help"]) == 0
    assert "--particles" in capsys.readouterr().out
