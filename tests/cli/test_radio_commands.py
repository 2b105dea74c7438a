"""`gmfloc radio simulate | localize | bench` and `gmfloc demo`: outputs, JSON shapes, bad input."""

from __future__ import annotations

import csv
import json
import math
import re
import shlex
import shutil

import numpy as np
import pytest

import gmfloc
from gmfloc.cli.main import build_parser, main
from gmfloc.radio.logs import COLUMNS, read_log
from gmfloc.radio.sim import load_scenario
from gmfloc.studies.radio import FILTER_METRICS
from support import run_cli

PNG = b"\x89PNG\r\n\x1a\n"
FAST = ["--workers", "1", "--no-progress"]
FOUR = ["gmf", "pgm-ds", "pgm-du", "pf"]
ESTIMATES_HEADER = ("t,robot,x,y,snr,est_x,est_y,cov_xx,cov_xy,cov_yy,n_components,"
                    "iteration_time_s,error_m")
# the keys the issue names for one robot's localisation summary
LOCALIZE_KEYS = {"filter", "steps", "mean_error_m", "final_error_m", "iteration_time_s",
                 "final_estimate"}
# the keys the issue names for one filter of one bench scenario
BENCH_KEYS = {"mean_error_m", "std_error_m", "iteration_time_s", "iteration_time_iqr_s",
              "mean_mixtures"}


_main = run_cli  # conftest: main(argv) with stdout/stderr captured


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    """The nlos scenario simulated with seed 1: ``run.csv`` and its side file ``run.json``."""
    d = tmp_path_factory.mktemp("sim")
    rc, out, err = _main(["radio", "simulate", "--scenario", "nlos", "--seed", "1",
                          "--out", str(d / "run.csv")])
    assert rc == 0, err
    assert "run.csv" in out and "run.json" in out
    return d / "run.csv"


def _localize(capsys, log, out, *extra):
    rc = main(["radio", "localize", str(log), "--out", str(out), "--json", *extra])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    printed = json.loads(captured.out)
    assert json.loads((out / "summary.json").read_text()) == printed
    return printed


def _check_summary(s, filt="gmf", truth=True):
    assert LOCALIZE_KEYS <= set(s)
    assert s["filter"] == filt
    assert isinstance(s["steps"], int) and s["steps"] > 0
    assert isinstance(s["iteration_time_s"], float)
    assert math.isfinite(s["iteration_time_s"]) and s["iteration_time_s"] > 0
    assert 0 <= s["iteration_time_iqr_s"] < 1.0  # the median and its IQR, as the tables
    fe = s["final_estimate"]
    assert isinstance(fe, list) and len(fe) == 2
    assert all(isinstance(v, float) and math.isfinite(v) for v in fe)
    for key in ("mean_error_m", "final_error_m"):
        if truth:
            assert isinstance(s[key], float) and math.isfinite(s[key]) and s[key] >= 0
        else:
            assert s[key] is None


def _estimates(out):
    with open(out / "estimates.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert ",".join(rows[0]) == ESTIMATES_HEADER
    return rows[1:]


def _input_rows(log):
    with open(log, newline="") as fh:
        return list(csv.reader(fh))[1:]


# --- simulate ------------------------------------------------------------------------
def test_simulate_writes_the_log_and_its_side_file(sim_log):
    lines = sim_log.read_text().splitlines()
    assert lines[0] == "t,robot,x,y,snr" == ",".join(COLUMNS)
    rows = _input_rows(sim_log)
    assert len(rows) > 10 and all(len(r) == 5 for r in rows)
    assert any(r[4] == "" for r in rows) and any(r[4] != "" for r in rows)  # some no-readings
    meta = json.loads(sim_log.with_suffix(".json").read_text())
    assert {"sources", "assignment", "scenario", "seed", "prior"} <= set(meta)
    assert meta["seed"] == 1
    assert set(meta["prior"]) == {"mean", "cov"}
    assert np.shape(meta["prior"]["mean"]) == (2,) and np.shape(meta["prior"]["cov"]) == (2, 2)

    sc = load_scenario("nlos")
    log = read_log(sim_log)
    assert len(log) == len(rows)
    assert log.robots() == list(sc.robots)
    assert set(meta["assignment"]) == set(sc.robots)
    assert {s: list(xy)[:2] for s, xy in meta["sources"].items()} == {
        s: list(xy) for s, xy in sc.sources.items()}
    for robot in log.robots():
        tr = log.track(robot)
        np.testing.assert_array_equal(tr.source_xy, sc.sources[sc.assignment[robot]])
        assert np.all(np.diff(tr.t) >= 0)


def test_simulate_is_reproducible(sim_log, tmp_path, monkeypatch):
    files = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        (tmp_path / name).mkdir()
        monkeypatch.chdir(tmp_path / name)
        rc, _, err = _main(["radio", "simulate", "--scenario", "nlos", "--seed", str(seed),
                            "--out", "run.csv"])
        assert rc == 0, err
        files[name] = ((tmp_path / name / "run.csv").read_bytes(),
                       (tmp_path / name / "run.json").read_bytes())
    assert files["a"] == files["b"]  # same seed, same command: identical bytes (both files)
    assert files["a"][0] == sim_log.read_bytes()
    assert files["c"][0] != files["a"][0]
    assert json.loads(files["c"][1])["seed"] == 2


# --- localize ------------------------------------------------------------------------
def test_localize_one_robot(sim_log, tmp_path, capsys):
    out = tmp_path / "loc"
    s = _localize(capsys, sim_log, out, "--robot", "r1", "--filter", "gmf",
                  "--particles", "300")
    _check_summary(s)
    assert "robots" not in s
    assert s["mean_error_m"] < 25.0  # loose sanity bound on the nlos log
    rows = _estimates(out)
    inp = [r for r in _input_rows(sim_log) if r[1] == "r1"]
    assert s["steps"] == len(rows) == len(inp)
    assert [r[:5] for r in rows] == [[str(float(r[0])), *r[1:]] for r in inp]
    err = np.array([float(r[12]) for r in rows])
    assert np.mean(err) == pytest.approx(s["mean_error_m"], rel=1e-4)
    assert float(rows[-1][5]) == pytest.approx(s["final_estimate"][0], rel=1e-5)
    assert all(r[10] == "300" for r in rows)


def test_localize_several_robots_and_text_output(sim_log, tmp_path, capsys):
    out = tmp_path / "loc"
    s = _localize(capsys, sim_log, out, "--particles", "100")
    assert set(s) == {"robots", "config", "warnings"} and list(s["robots"]) == ["r1", "r2"]
    assert s["warnings"] == []
    for r in s["robots"].values():
        _check_summary(r)
    rows = _estimates(out)
    inp = _input_rows(sim_log)
    assert len(rows) == len(inp)
    assert sorted((float(r[0]), r[1]) for r in rows) == sorted((float(r[0]), r[1]) for r in inp)
    rc = main(["radio", "localize", str(sim_log), "--particles", "100",
               "--out", str(tmp_path / "txt")])
    assert rc == 0
    text = capsys.readouterr().out.strip().splitlines()
    assert len(text) == 2 and text[0].startswith("r1: gmf") and text[1].startswith("r2: gmf")
    assert "mean error" in text[0]


def test_localize_without_truth_gives_null_errors(sim_log, tmp_path, capsys):
    bare = tmp_path / "bare.csv"
    shutil.copy(sim_log, bare)  # the CSV only: no side file, so no truth and no prior
    out = tmp_path / "loc"
    s = _localize(capsys, bare, out, "--robot", "r1", "--particles", "100")
    _check_summary(s, truth=False)
    assert all(r[12] == "" for r in _estimates(out))
    # --truth supplies the side file from elsewhere
    t = _localize(capsys, bare, tmp_path / "loc2", "--robot", "r1", "--particles", "100",
                  "--truth", str(sim_log.with_suffix(".json")))
    _check_summary(t)
    rc = main(["radio", "localize", str(bare), "--robot", "r1", "--particles", "100",
               "--out", str(tmp_path / "txt")])
    assert rc == 0 and "mean error unknown" in capsys.readouterr().out


@pytest.mark.parametrize("option", ["mi_bound=project", "gmf.branches=split"])
def test_localize_accepts_filter_options(option, sim_log, tmp_path, capsys):
    s = _localize(capsys, sim_log, tmp_path / "loc", "--robot", "r1", "--particles", "100",
                  "--option", option)
    _check_summary(s)


def test_localize_other_filter(sim_log, tmp_path, capsys):
    s = _localize(capsys, sim_log, tmp_path / "loc", "--robot", "r2", "--particles", "100",
                  "--filter", "pf")
    _check_summary(s, filt="pf")


def test_localize_records_its_settings_and_names_no_n_for_the_ekf(sim_log, tmp_path, capsys):
    s = _localize(capsys, sim_log, tmp_path / "loc", "--robot", "r2", "--particles", "100",
                  "--filter", "pf", "--seed", "5")
    c = s["config"]
    assert (c["filter"], c["particles"], c["seed"]) == ("pf", 100, 5)
    assert c["gmfloc_version"] == gmfloc.__version__ and isinstance(c["options"], dict)
    assert c["command"].startswith("gmfloc radio localize ")
    rc = main(["radio", "localize", str(sim_log), "--out", str(tmp_path / "e"), "--robot", "r1",
               "--filter", "ekf"])
    out = capsys.readouterr().out
    assert rc == 0 and out.startswith("r1: ekf, ") and "N=" not in out
    assert json.loads((tmp_path / "e" / "summary.json").read_text())["config"]["particles"] is None


def test_simulate_into_a_missing_folder_is_bad_input(tmp_path, capsys):
    out = tmp_path / "no" / "such"
    rc = main(["radio", "simulate", "--out", str(out / "run.csv")])
    _assert_usage_error(rc, capsys.readouterr(), tmp_path / "no", "does not exist")


def _numbers(s):
    return {k: v for k, v in s.items()
            if k not in ("iteration_time_s", "iteration_time_iqr_s", "config")}


def test_localize_model_file_changes_the_result(sim_log, tmp_path, capsys):
    base = ["--robot", "r1", "--particles", "100"]
    default = _localize(capsys, sim_log, tmp_path / "d", *base)
    model = tmp_path / "model.json"
    model.write_text(json.dumps({"p2_nlos": 45.0, "q_var": 0.2}))
    changed = _localize(capsys, sim_log, tmp_path / "m", *base, "--model", str(model))
    _check_summary(changed)
    assert changed["final_estimate"] != default["final_estimate"]
    assert changed["mean_error_m"] != default["mean_error_m"]
    # the default parameters written explicitly give the default result
    model.write_text(json.dumps({"q_var": 0.5, "d_th": 15.5}))
    same = _localize(capsys, sim_log, tmp_path / "s", *base, "--model", str(model))
    assert _numbers(same) == _numbers(default)


def _shifted_log(log, tmp_path, shift_db):
    """``log`` with every reading moved by ``shift_db`` (a receiver logging dBm), its truth
    kept (the side file without the fingerprint of the original CSV)."""
    with open(log, newline="") as fh:
        header = next(csv.reader(fh))
    rows = [header] + [[*r[:-1], r[-1] if r[-1] == "" else repr(float(r[-1]) + shift_db)]
                       for r in _input_rows(log)]
    out = tmp_path / "shifted.csv"
    with open(out, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    side = json.loads(log.with_suffix(".json").read_text())
    side.pop("csv_sha256", None)
    out.with_suffix(".json").write_text(json.dumps(side))
    return out


def test_localize_generic_model_does_not_depend_on_the_readings_scale(sim_log, tmp_path,
                                                                      capsys):
    """``--model generic`` (offset and slope in the state, the offset's prior centred on
    the first reading): the log 100 dB lower gives the same estimates (to round-off),
    where the default model with ``--estimate-offset`` is thrown off (measured on this
    log's r1, N = 300: time-averaged error 9.4 → 21.2 m; generic 7.7 m on both)."""
    base = ["--robot", "r1", "--particles", "300"]
    low = _shifted_log(sim_log, tmp_path, -100.0)
    a = _localize(capsys, sim_log, tmp_path / "a", *base, "--model", "generic")
    b = _localize(capsys, low, tmp_path / "b", *base, "--model", "generic")
    _check_summary(a)
    np.testing.assert_allclose(a["final_estimate"], b["final_estimate"], atol=1e-6)
    assert abs(a["mean_error_m"] - b["mean_error_m"]) < 1e-6
    assert abs((a["final_offset_db"] - b["final_offset_db"]) - 100.0) < 1e-6
    assert a["config"]["model"] == "generic"
    off = _localize(capsys, sim_log, tmp_path / "c", *base, "--estimate-offset")
    off_low = _localize(capsys, low, tmp_path / "d", *base, "--estimate-offset")
    assert off_low["mean_error_m"] > 2.0 * a["mean_error_m"]
    # … and says so: the readings lie below anything the model predicts in the area
    assert a["warnings"] == b["warnings"] == off["warnings"] == []
    assert len(off_low["warnings"]) == 1 and off_low["warnings"][0].startswith("robot 'r1'")
    assert "--model generic" in off_low["warnings"][0]
    both = _localize(capsys, sim_log, tmp_path / "e", *base, "--estimate-offset",
                     "--estimate-slope")  # the two states together, offset prior at 0
    _check_summary(both)


def test_localize_same_seed_same_numbers(sim_log, tmp_path, capsys):
    base = ["--particles", "100", "--seed", "7"]
    a = _localize(capsys, sim_log, tmp_path / "a", *base)
    b = _localize(capsys, sim_log, tmp_path / "b", *base)
    for r in ("r1", "r2"):
        assert _numbers(a["robots"][r]) == _numbers(b["robots"][r])
    c = _localize(capsys, sim_log, tmp_path / "c", "--particles", "100", "--seed", "8")
    assert c["robots"]["r1"]["final_estimate"] != a["robots"]["r1"]["final_estimate"]


# --- bench ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """``radio bench --scenario both`` at N = 100, one run: (out dir, printed JSON, argv)."""
    out = tmp_path_factory.mktemp("bench") / "res"
    argv = ["radio", "bench", "--scenario", "both", "--runs", "1", "--particles", "100",
            "--filters", ",".join(FOUR), *FAST, "--out", str(out), "--json"]
    rc, printed, err = _main(argv)
    assert rc == 0, err
    return out, json.loads(printed), argv


def test_bench_json_structure(bench):
    out, report, _ = bench
    assert {"config", "scenarios"} <= set(report)
    assert set(report["scenarios"]) == {"los", "nlos"}
    c = report["config"]
    assert c["scenarios"] == ["los", "nlos"] and c["filters"] == FOUR
    assert (c["particles"], c["runs"], c["workers"]) == (100, 1, 1)
    for sc in report["scenarios"].values():
        assert list(sc["filters"]) == FOUR
        for name, m in sc["filters"].items():
            assert BENCH_KEYS <= set(m) and set(FILTER_METRICS) <= set(m)
            for key, v in m.items():
                assert isinstance(v, float) and math.isfinite(v), (name, key, m)
                # a log density (nats) is negative; every other metric is not
                assert (v < 0) if key == "log_evidence" else (v >= 0), (name, key, m)
        for m in sc["filters"].values():
            assert 0.0 <= m["coverage95"] <= 1.0 and m["mean_nees"] > 0.0
        assert sc["filters"]["gmf"]["mean_mixtures"] == 100.0
        assert sc["filters"]["pf"]["mean_mixtures"] == 100.0
    assert json.loads((out / "results.json").read_text()) == report
    assert c["command"].startswith("gmfloc radio bench --scenario both")


def test_bench_writes_the_figures_and_the_table(bench):
    out, _, argv = bench
    names = {"results.json", "table.md", "violin_error.png", "violin_time.png",
             "error_vs_time.png"}
    for s in ("los", "nlos"):
        names |= {f"{s}_environment.png", f"{s}_error.png", f"{s}_beliefs.png",
                  f"{s}_gmf_belief.gif"}
    assert names <= {p.name for p in out.iterdir()}
    for name in names:
        data = (out / name).read_bytes()
        if name.endswith(".png"):
            assert data[:8] == PNG, name
        elif name.endswith(".gif"):
            assert data[:4] == b"GIF8", name
    table = (out / "table.md").read_text()
    assert "gmfloc radio bench --scenario both --runs 1 --particles 100" in table
    assert shlex.join(["gmfloc", *argv]) in table
    assert all(f"| {f}" in table for f in FOUR)


# --- demo ----------------------------------------------------------------------------
def test_demo_default_out():
    args = build_parser().parse_args(["demo"])
    assert args.out == "results/demo" and args.scenario == "nlos"
    assert args.filters == ",".join(FOUR)


def test_demo(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--runs", "1", "--particles", "100", *FAST, "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "scenario nlos" in captured.out
    assert "iteration (ms): median (IQR)" in captured.out
    assert len(re.findall(r"\| +\d+\.\d{3} \(\d+\.\d{3}\) \|", captured.out)) == len(FOUR)
    for f in FOUR:
        assert f"| {f} " in captured.out
    names = {"results.json", "table.md", "nlos_environment.png", "nlos_error.png",
             "nlos_beliefs.png", "nlos_gmf_belief.gif", "violin_error.png", "violin_time.png",
             "error_vs_time.png"}
    assert names <= {p.name for p in out.iterdir()}
    assert (out / "nlos_beliefs.png").read_bytes()[:8] == PNG
    assert (out / "nlos_gmf_belief.gif").read_bytes()[:4] == b"GIF8"
    assert list(json.loads((out / "results.json").read_text())["scenarios"]) == ["nlos"]


# --- bad input -----------------------------------------------------------------------
def _assert_usage_error(rc, captured, out, *needles):
    assert rc == 2, captured
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gmfloc: error:"), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()


# (data line index to replace (0 = the first row after the header), new line, problem)
BAD_ROWS = [
    (4, "4,r1,1.0,2.0", "expected 5 columns"),
    (4, "4,r1,1.0,2.0,30,1", "expected 5 columns"),
    (4, "4,r1,abc,2.0,30", "x is not a number"),
    (4, "x,r1,1.0,2.0,30", "t is not a number"),
    (4, "4,r1,1.0,2.0,loud", "snr is not a number"),
    (4, "4,r1,nan,2.0,30", "x must be finite"),
    (4, "4,r1,1.0,inf,30", "y must be finite"),
    (4, "0.5,r1,1.0,2.0,30", "time goes backwards"),
    (4, "4,,1.0,2.0,30", "empty robot id"),
]


@pytest.mark.parametrize(("index", "line", "problem"), BAD_ROWS)
def test_malformed_log_rows(index, line, problem, sim_log, tmp_path, capsys):
    lines = sim_log.read_text().splitlines()
    assert lines[index + 1].split(",")[1] == "r1"  # the replaced row is r1's (t = 2)
    lines[index + 1] = line
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "res"
    rc = main(["radio", "localize", str(bad), "--particles", "50", "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, f"bad.csv:{index + 2}:", problem)


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ("t,robot,x,y\n0,r1,1,2\n", ["bad.csv:1:", "header"]),
        ("", ["bad.csv", "empty file"]),
        ("t,robot,x,y,snr\n", ["bad.csv", "no data rows"]),
        ("t,robot,x,y,snr\n0,r1,1,2,30\n0,r2,5,5,\n1,r1,1,3,28\n1,r2,5,6,\n",
         ["bad.csv", "'r2'", "no readings"]),
    ],
)
def test_bad_log_files(text, needles, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text(text)
    out = tmp_path / "res"
    rc = main(["radio", "localize", str(bad), "--particles", "50", "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, *needles)


@pytest.fixture
def model_files(tmp_path):
    (tmp_path / "notjson.json").write_text("{p1_los: 1")
    (tmp_path / "unknown.json").write_text('{"p1_los": -20.0, "bogus": 1}')
    (tmp_path / "badvalue.json").write_text('{"q_var": -1}')
    (tmp_path / "array.json").write_text("[1, 2]")
    return tmp_path


LOCALIZE_BAD = [
    (["--filter", "nope"], ["nope"]),
    (["--option", "bogus=1"], ["bogus"]),
    (["--option", "gmf.bogus=1"], ["bogus"]),
    (["--option", "mi_bound=sideways"], ["sideways"]),
    (["--option", "pf.ess_threshold=0.5"], ["pf"]),
    (["--option", "noequals"], ["noequals"]),
    (["--particles", "0"], ["--particles"]),
    (["--particles", "-3"], ["--particles"]),
    (["--seed", "-1"], []),
    (["--robot", "r9"], ["r9"]),
    (["--model", "{d}/missing.json"], ["--model", "missing.json"]),
    (["--model", "{d}/notjson.json"], ["--model", "notjson.json", "JSON"]),
    (["--model", "{d}/unknown.json"], ["--model", "unknown.json", "bogus"]),
    (["--model", "{d}/badvalue.json"], ["--model", "q_var"]),
    (["--model", "{d}/array.json"], ["--model", "array.json"]),
    (["--truth", "{d}/missing.json"], ["missing.json"]),
    (["--truth", "{d}/notjson.json"], ["notjson.json"]),
]


@pytest.mark.parametrize(("args", "needles"), LOCALIZE_BAD)
def test_localize_bad_input(args, needles, sim_log, model_files, tmp_path, capsys):
    out = tmp_path / "res"
    args = [a.format(d=model_files) for a in args]
    rc = main(["radio", "localize", str(sim_log), "--particles", "50", *args,
               "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, *needles)


def test_localize_missing_log(tmp_path, capsys):
    out = tmp_path / "res"
    rc = main(["radio", "localize", str(tmp_path / "nothere.csv"), "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, "nothere.csv")


def test_localize_bad_prior_std_without_side_file(sim_log, tmp_path, capsys):
    bare = tmp_path / "bare.csv"
    shutil.copy(sim_log, bare)
    out = tmp_path / "res"
    rc = main(["radio", "localize", str(bare), "--prior-std", "0", "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, "prior_std")


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (["--scenario", "nope"], ["nope"]),
        (["--scenario", "{d}/nothere.json"], ["nothere.json"]),
        (["--seed", "-1"], []),
    ],
)
def test_simulate_bad_input(args, needles, tmp_path, capsys):
    out = tmp_path / "res"
    args = [a.format(d=tmp_path) for a in args]
    rc = main(["radio", "simulate", *args, "--out", str(out / "run.csv")])
    _assert_usage_error(rc, capsys.readouterr(), out, *needles)


def test_simulate_out_must_be_csv(tmp_path, capsys):
    out = tmp_path / "run.txt"
    rc = main(["radio", "simulate", "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, "--out")
    assert not out.with_suffix(".json").exists()


STUDY_BAD = [
    (["--scenario", "nope"], ["nope"]),
    (["--filters", "gmf,nope"], ["nope"]),
    (["--filters", ","], []),
    (["--option", "gmf.bogus=1"], ["bogus"]),
    (["--option", "bogus=1"], ["bogus=1"]),
    (["--particles", "0"], ["--particles"]),
    (["--runs", "0"], ["--runs"]),
    (["--workers", "0"], ["--workers"]),
    (["--model", "{d}/missing.json"], ["--model", "missing.json"]),
    (["--model", "{d}/notjson.json"], ["--model", "notjson.json"]),
    (["--model", "{d}/unknown.json"], ["--model", "bogus"]),
    (["--bogus"], ["--bogus"]),
]


@pytest.mark.parametrize("command", [["radio", "bench"], ["demo"]])
@pytest.mark.parametrize(("args", "needles"), STUDY_BAD)
def test_bench_and_demo_bad_input(command, args, needles, model_files, tmp_path, capsys):
    out = tmp_path / "res"
    args = [a.format(d=model_files) for a in args]
    rc = main([*command, "--runs", "1", "--particles", "50", *FAST, *args, "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, *needles)


def test_radio_without_action(capsys):
    assert main(["radio"]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("gmfloc: error:") and len(captured.err.splitlines()) == 1


# --- bugs these tests found (fixed) ----------------------------------------------------
@pytest.mark.parametrize("command", ["localize", "bench"])
def test_model_dim_3_is_bad_input(command, sim_log, tmp_path, capsys):
    model = tmp_path / "dim3.json"
    model.write_text('{"dim": 3}')
    out = tmp_path / "res"
    if command == "localize":
        argv = ["radio", "localize", str(sim_log), "--robot", "r1"]
    else:
        argv = ["radio", "bench", "--scenario", "nlos", "--runs", "1", "--filters", "gmf", *FAST]
    rc = main([*argv, "--particles", "50", "--model", str(model), "--out", str(out)])
    _assert_usage_error(rc, capsys.readouterr(), out, "dim")


def test_estimates_csv_quotes_robot_ids(sim_log, tmp_path, capsys):
    rows = _input_rows(sim_log)
    log = tmp_path / "comma.csv"
    with open(log, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COLUMNS)
        w.writerows([r[0], "r,1" if r[1] == "r1" else r[1], *r[2:]] for r in rows)
    assert read_log(log).robots() == ["r,1", "r2"]
    s = _localize(capsys, log, tmp_path / "loc2", "--particles", "50")
    assert list(s["robots"]) == ["r,1", "r2"]
    est = _estimates(tmp_path / "loc2")
    assert {len(r) for r in est} == {13}
    assert {r[1] for r in est} == {"r,1", "r2"}


def test_localize_duplicate_robot_is_run_once_or_rejected(sim_log, tmp_path, capsys):
    out = tmp_path / "loc"
    rc = main(["radio", "localize", str(sim_log), "--robot", "r1,r1", "--particles", "50",
               "--out", str(out), "--json"])
    captured = capsys.readouterr()
    if rc == 2:  # rejected as bad input
        _assert_usage_error(rc, captured, out, "r1")
        return
    assert rc == 0
    assert len(_estimates(out)) == len([r for r in _input_rows(sim_log) if r[1] == "r1"])


def test_localize_with_an_area_and_without_recovery_or_tempering(sim_log, tmp_path, capsys):
    """--area: every estimate inside it, the summary names it and counts recoveries."""
    area = [20.0, 10.0, 45.0, 30.0]
    s = _localize(capsys, sim_log, tmp_path / "a", "--robot", "r1", "--particles", "200",
                  "--area", ",".join(map(str, area)))
    assert s["area"] == area and isinstance(s["recoveries"], int)
    for row in _estimates(tmp_path / "a"):
        x, y = float(row[5]), float(row[6])
        assert area[0] <= x <= area[2] and area[1] <= y <= area[3]
    s2 = _localize(capsys, sim_log, tmp_path / "b", "--robot", "r1", "--particles", "200",
                   "--no-recovery", "--no-tempering")
    assert s2["recoveries"] == 0 and s2["area"] != area  # the scenario's own area


def test_track_with_an_area_and_heights(monkeypatch, capsys):
    """--area bounds the tracker; a "z" field is accepted (the robot's height)."""
    import io
    import sys

    lines = "".join(json.dumps({"t": float(t), "x": 1.0 + t, "y": 2.0, "z": 0.5,
                                "snr": 30.0}) + "\n" for t in range(5))
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(lines.encode()),
                                                       encoding="utf-8"))
    rc = main(["radio", "track", "--particles", "50", "--area", "0,0,4,4"])
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 0 and len(out) == 6
    for est in out[:-1]:
        assert 0 <= est["estimate"][0] <= 4 and 0 <= est["estimate"][1] <= 4
    assert out[-1]["summary"]["area"] == [0, 0, 4, 4]
    assert out[-1]["summary"]["recoveries"] == 0
