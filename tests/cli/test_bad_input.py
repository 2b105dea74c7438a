"""Bad input to the ``gmfloc radio`` commands: one ``gmfloc: error:`` line, exit 2, nothing
written — never a traceback from deep inside NumPy / numba / LAPACK, never a silent
wrong answer. Real processes where the operating system is part of the input
(``> /dev/full``, ``< /dev/zero``, ``SIGINT``)."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from support import run_cli

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
FEW = ["--particles", "50"]


def _one_error_line(rc: int, err: str, *needles: str) -> str:
    """The single ``gmfloc: error:`` line of a refused command (exit status 2)."""
    lines = err.splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("gmfloc: error: "), lines
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


class _NoRead:
    """A stdin that fails the test if anything reads it."""

    buffer = None

    def readline(self, *args):  # pragma: no cover - reached only by a regression
        raise AssertionError("stdin was read")

    read = readline


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory) -> Path:
    """A short simulated nlos log (``run.csv`` and its side file ``run.json``)."""
    d = tmp_path_factory.mktemp("sim")
    rc, _, err = run_cli(["radio", "simulate", "--scenario", "nlos", "--seed", "3",
                          "--out", d / "run.csv"])
    assert rc == 0, err
    return d / "run.csv"


def _variant(sim_log: Path, d: Path, *, prior=None, row=None, meta=None,
             empty=None) -> Path:
    """A copy of ``sim_log`` in ``d`` with its side file's prior replaced (``prior``), one
    row's fields replaced (``row``: {column: text}, on the first row), other side-file
    keys replaced (``meta``), or every reading of the robots ``empty`` removed."""
    d.mkdir(parents=True, exist_ok=True)
    lines = sim_log.read_text().splitlines()
    header = lines[0].split(",")
    if row:
        cells = lines[1].split(",")
        for col, text in row.items():
            cells[header.index(col)] = text
        lines[1] = ",".join(cells)
    if empty is not None:
        out = [lines[0]]
        for line in lines[1:]:
            cells = line.split(",")
            if empty == "all" or cells[1] in empty:
                cells[header.index("snr")] = ""
            out.append(",".join(cells))
        lines = out
    (d / "run.csv").write_text("\n".join(lines) + "\n")
    side = json.loads(sim_log.with_suffix(".json").read_text())
    side.pop("csv_sha256", None)  # the CSV was edited: a hand-made pair
    if prior is not None:
        side["prior"] = prior
    side.update(meta or {})
    (d / "run.json").write_text(json.dumps(side))
    return d / "run.csv"


# --- localize: positions, side-file priors, --prior-std ------------------------------------
LOG_CASES = [
    pytest.param({"row": {"x": "1e200"}}, "must be within ±1e+07 m", id="pose-x-1e200"),
    pytest.param({"row": {"y": "-1e200"}}, "must be within ±1e+07 m", id="pose-y-minus-1e200"),
    pytest.param({"row": {"x": "1e8"}}, "must be within ±1e+07 m", id="pose-x-1e8"),
    pytest.param({"prior": {"mean": [30, 17], "cov": [[1, 2], [2, 1]]}}, "positive definite",
                 id="prior-not-spd"),
    pytest.param({"prior": {"mean": [30, 17], "cov": [[0, 0], [0, 0]]}}, "positive definite",
                 id="prior-zero"),
    pytest.param({"prior": {"mean": [30, 17], "cov": [[1, 0.5], [0, 1]]}}, "symmetric",
                 id="prior-asymmetric"),
    pytest.param({"prior": {"mean": [1e300, 17], "cov": [[1, 0], [0, 1]]}}, "within ±1e+07 m",
                 id="prior-mean-1e300"),
    pytest.param({"prior": {"mean": [30, 17], "cov": [[1e300, 0], [0, 1]]}}, "within ±1e+14 m²",
                 id="prior-cov-1e300"),
    pytest.param({"prior": {"mean": [30, 17], "cov": [[1e-300, 0], [0, 1]]}}, "variances",
                 id="prior-cov-1e-300"),
    pytest.param({"prior": {"mean": [30, 17, 0], "cov": [[1, 0], [0, 1]]}}, "prior",
                 id="prior-mean-3"),
]


@pytest.mark.parametrize(("change", "needle"), LOG_CASES)
def test_localize_refuses_absurd_logs_and_priors(sim_log, tmp_path, change, needle):
    log = _variant(sim_log, tmp_path / "log", **change)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["radio", "localize", log, "--out", out, *FEW])
    _one_error_line(rc, err, needle)
    assert stdout == "" and not out.exists()


@pytest.mark.parametrize("std", ["1e200", "1e-300", "1e8", "0.0009", "0", "-1", "nan", "inf"])
def test_localize_refuses_absurd_prior_std(sim_log, tmp_path, std):
    out = tmp_path / "out"
    rc, _, err = run_cli(["radio", "localize", sim_log, "--out", out, "--prior-std", std, *FEW])
    _one_error_line(rc, err, "prior_std")
    assert not out.exists()


MODELS = [
    pytest.param({"R_max": 1e300}, "R_max", id="R_max-1e300"),
    pytest.param({"R_min": 1e-300, "R_max": 1e-300}, "R_min", id="R-1e-300"),
    pytest.param({"p1_los": 1e300}, "p1_los", id="p1_los-1e300"),
    pytest.param({"p1_nlos": 1e300}, "p1_nlos", id="p1_nlos-1e300"),
    pytest.param({"p2_los": -1e300}, "p2_los", id="p2_los-minus-1e300"),
    pytest.param({"d_min": 1e-300}, "d_min", id="d_min-1e-300"),
    pytest.param({"d_th": 1e300}, "d_th", id="d_th-1e300"),
    pytest.param({"q_var": 1e300}, "q_var", id="q_var-1e300"),
    pytest.param({"z_hi": 1e300}, "z_hi", id="z_hi-1e300"),
    pytest.param({"model": {"R_max": 1e300}}, "R_max", id="model-file-form"),
    pytest.param({"model": {}, "calibration": {"offset_std_db": 1e300}}, "offset_std_db",
                 id="offset-std-1e300"),
    pytest.param({"dim": "2"}, "dim", id="dim-string"),
    pytest.param([1, 2], "JSON object", id="not-an-object"),
    pytest.param("DEEP-LIST", "nested too deeply", id="nested-list-100000"),
    pytest.param("DEEP-DICT", "nested too deeply", id="nested-dict-100000"),
    pytest.param("NOT-UTF8", "not valid JSON", id="not-utf-8"),
]


def _model_file(path: Path, doc) -> Path:
    if doc == "DEEP-LIST":
        path.write_text("[" * 100_000 + "]" * 100_000)
    elif doc == "DEEP-DICT":
        path.write_text('{"a":' * 100_000 + "1" + "}" * 100_000)
    elif doc == "NOT-UTF8":
        path.write_bytes(b'{"R_max": "\xff"}')
    else:
        path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(("doc", "needle"), MODELS)
def test_localize_refuses_absurd_model_files(sim_log, tmp_path, doc, needle):
    model = _model_file(tmp_path / "model.json", doc)
    out = tmp_path / "out"
    rc, _, err = run_cli(["radio", "localize", sim_log, "--out", out, "--model", model,
                          "--estimate-offset", *FEW])
    _one_error_line(rc, err, "--model", needle)
    assert not out.exists()


@pytest.mark.parametrize(("doc", "needle"), MODELS[:4] + MODELS[-3:-1])
def test_track_refuses_absurd_model_files_before_reading(tmp_path, monkeypatch, doc, needle):
    model = _model_file(tmp_path / "model.json", doc)
    monkeypatch.setattr(sys, "stdin", _NoRead())
    rc, out, err = run_cli(["radio", "track", "--model", model, *FEW])
    _one_error_line(rc, err, "--model", needle)
    assert out == ""


@pytest.mark.parametrize("command", ["localize", "calibrate"])
@pytest.mark.parametrize("robots", [",,,", ",", " , "])
def test_a_robot_list_naming_no_robot_is_refused(sim_log, tmp_path, command, robots):
    out = tmp_path / ("out" if command == "localize" else "model.json")
    rc, _, err = run_cli(["radio", command, sim_log, "--robot", robots, "--out", out, *(
        FEW if command == "localize" else [])])
    _one_error_line(rc, err, "--robot")
    assert not out.exists()


@pytest.mark.parametrize("option", ["--sources", "--runs"])
def test_evaluate_refuses_a_list_naming_nothing(sim_log, tmp_path, option):
    rc, _, err = run_cli(["radio", "evaluate", sim_log, option, ",,,", "--out", tmp_path / "o",
                          *FEW])
    _one_error_line(rc, err, option)
    assert not (tmp_path / "o").exists()


# --- track: settings refused before any input is read -----------------------------------
@pytest.mark.parametrize("argv", [
    ["--prior-std", "1e-300"],
    ["--prior-std", "1e200"],
    ["--prior-mean", "1e300,0"],
    ["--prior-mean", "0,-1e8"],
    ["--prior-mean", "1e300,0", "--prior-std", "1"],
    ["--max-gap", "0"],
    ["--max-gap", "-5"],
    ["--max-gap", "nan"],
    ["--max-gap", "1e300"],
    ["--estimate-offset", "--offset-std", "1e200"],
    ["--estimate-offset", "--offset-std", "0"],
    ["--option", "bandwidth=1e200"],
    ["--area", "0,0,1"],
    ["--area", "0,0,-1,1"],
    ["--area", "0,0,nan,1"],
    ["--area", "a,b,c,d"],
    ["--area", "0,0,1e300,1"],
    ["--model", "generik"],
])
def test_track_refuses_absurd_settings_before_reading(monkeypatch, argv):
    monkeypatch.setattr(sys, "stdin", _NoRead())
    rc, out, err = run_cli(["radio", "track", *argv, *FEW])
    _one_error_line(rc, err)
    assert out == ""


def _track_stdin(monkeypatch, data: bytes, *argv: str) -> tuple[int, list[dict], list[str]]:
    """``gmfloc radio track`` on the bytes ``data``: (status, JSON lines out, stderr lines)."""
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8"))
    rc, out, err = run_cli(["radio", "track", *FEW, *argv])
    return rc, [json.loads(line) for line in out.splitlines()], err.splitlines()


def _row(t, **kw) -> bytes:
    return (json.dumps({"t": t, "x": 1.0, "y": 2.0, "snr": 30.0, **kw}) + "\n").encode()


def test_track_refuses_over_long_lines_and_cuts_echoes(monkeypatch):
    data = (_row(0.0) + b"x" * (3 << 20) + b"\n"  # 3 MiB of garbage: skipped whole
            + _row(1.0, snr="s" * 10_000_000)  # a 10 MB value: longer than a line may be
            + _row(2.0, snr="s" * 500_000)  # within the limit, echoed cut short
            + b"\0" * (2 << 20))  # a stream that ends without a newline
    rc, out, err = _track_stdin(monkeypatch, data)
    assert rc == 0
    assert [o["k"] for o in out[:-1]] == [1]
    summary = out[-1]["summary"]
    assert (summary["lines"], summary["rejected"], summary["end"]) == (5, 4, "eof")
    assert err[0].startswith("gmfloc: line 2: longer than 1048576 bytes (3145729 bytes)")
    assert err[1].startswith("gmfloc: line 3: longer than 1048576 bytes")
    assert err[2].startswith("gmfloc: line 4: snr: expected a number or null (no reading), "
                             "got 'sss") and err[2].endswith("… (500002 characters)")
    assert err[3].startswith("gmfloc: line 5: longer than 1048576 bytes (2097152 bytes)")
    assert len(err) == 4 and all(len(line) < 400 for line in err)


def test_track_bounds_times_and_forward_jumps(monkeypatch):
    data = (_row(1e308) + _row(0.0) + _row(1.0) + _row(1.0 + 86_400.5) + _row(2.0)
            + _row(-1e11) + _row(2.0 + 86_400.0))
    rc, out, err = _track_stdin(monkeypatch, data)
    assert rc == 0
    assert [o["t"] for o in out[:-1]] == [0.0, 1.0, 2.0, 2.0 + 86_400.0]
    assert out[-1]["summary"]["rejected"] == 3
    assert "line 1: t: 1e+308 is out of range (|t| <= 1e+10)" in err[0]
    assert "line 4: t: a jump of 86400.5 s forward" in err[1] and "--max-gap" in err[1]
    assert "line 6: t: -100000000000.0 is out of range" in err[2]
    rc, out, err = _track_stdin(monkeypatch, _row(0.0) + _row(1e6), "--max-gap", "inf")
    assert rc == 0 and [o["t"] for o in out[:-1]] == [0.0, 1e6] and err == []
    rc, out, err = _track_stdin(monkeypatch, _row(0.0) + _row(11.0), "--max-gap", "10")
    assert [o["t"] for o in out[:-1]] == [0.0] and "at most 10 s" in err[0]


# --- calibrate and evaluate --------------------------------------------------------------
@pytest.mark.parametrize(("change", "argv", "needle"), [
    ({"empty": ["r1"]}, ["--robot", "r1"], "robot 'r1' has no readings"),
    ({"empty": ["r1"]}, ["--robot", "r2,r1"], "robot 'r1' has no readings"),
    ({"empty": "all"}, [], "no readings at all"),
    ({"row": {"x": "1e200"}}, [], "must be within ±1e+07 m"),
    ({}, ["--robot", "r9"], "r9"),
])
def test_calibrate_refuses_logs_without_usable_readings(sim_log, tmp_path, change, argv,
                                                          needle):
    log = _variant(sim_log, tmp_path / "log", **change)
    out = tmp_path / "model.json"
    rc, _, err = run_cli(["radio", "calibrate", log, "--out", out, *argv])
    _one_error_line(rc, err, needle)
    assert not out.exists()


@pytest.mark.parametrize(("change", "needle"), [
    ({"meta": {"assignment": {"r1": "s1", "r2": "s9"}}}, "not among the sources"),
    ({"meta": {"assignment": {"r1": "s1"}}}, "robot 'r2' is not in the assignment"),
    ({"meta": {"sources": {"s1": [15.0, 26.0], "s2": [1e300, 3.0]}}}, "source 's2'"),
    ({"meta": {"sources": {"s1": [15.0, 26.0], "s2": "here"}}}, "source 's2'"),
    ({"row": {"x": "1e200"}}, "must be within ±1e+07 m"),
    ({"empty": "all"}, "no readings at all"),
    ({"empty": ["r1"]}, "no readings to calibrate on"),
])
def test_evaluate_refuses_bad_truth_and_readings(sim_log, tmp_path, change, needle):
    log = _variant(sim_log, tmp_path / "log", **change)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(["radio", "evaluate", log, "--filters", "gmf", "--out", out,
                               "--no-progress", *FEW])
    _one_error_line(rc, err, needle)
    assert stdout == "" and not out.exists()


# --- the operating system as input: full stdout, /dev/zero, Ctrl-C ------------------------
def _gmfloc(*argv: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gmfloc", *argv], env=ENV,
                            stderr=subprocess.PIPE, **kw)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_stdout_is_one_error_line_and_exit_2(sim_log, tmp_path):
    with open("/dev/full", "wb") as full:
        track = _gmfloc("radio", "track", *FEW, stdin=subprocess.PIPE, stdout=full)
        _, err = track.communicate(_row(0.0) + _row(1.0), timeout=120)
        localize = _gmfloc("radio", "localize", str(sim_log), "--out", str(tmp_path / "o"),
                           "--json", "--robot", "r1", *FEW, stdout=full)
        _, err2 = localize.communicate(timeout=120)
    for proc, text in ((track, err.decode()), (localize, err2.decode())):
        _one_error_line(proc.returncode, text, "No space left on device")


def test_a_closed_stdout_is_one_error_line_and_exit_2():
    track = _gmfloc("radio", "track", *FEW, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    track.stdout.close()  # the reader went away (``| head -0``)
    _, err = track.communicate(_row(0.0) * 50, timeout=120)
    _one_error_line(track.returncode, err.decode(), "stdout")


def _sigint_after(delay: float) -> tuple[int, str, str]:
    """``gmfloc radio track`` sent SIGINT ``delay`` s after the command line started to
    load (the first NumPy module imported, seen in ``-X importtime``'s lines, which are
    dropped from the stderr returned). Before that the process is the interpreter's own
    start-up (on a busy machine, a while) and a few module lookups by ``runpy``: a
    signal there is Python's, not the command's."""
    proc = subprocess.Popen([sys.executable, "-X", "importtime", "-m", "gmfloc", "radio",
                             "track", *FEW], env=ENV, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = []
    for line in proc.stderr:  # NumPy is first imported by gmfloc.cli.main's imports
        seen.append(line.decode())
        if line.decode().rsplit("|", 1)[-1].strip().startswith("numpy"):
            break
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    err_lines = [line for line in [*seen, *err.decode().splitlines(keepends=True)]
                 if not line.startswith("import time:")]
    return proc.returncode, out.decode(), "".join(err_lines)


@pytest.mark.parametrize("delay", [0.0, 0.3, 0.8])
def test_ctrl_c_during_track_start_up_exits_130_without_a_traceback(delay):
    rc, out, err = _sigint_after(delay)
    assert "Traceback" not in err, err
    # still starting (loading NumPy, numba, the filter): nothing on stdout, status 130 — or
    # death by SIGINT, which a shell reports as 130 too: Python's exit after an interrupt
    # that came during an import, however it was handled
    if rc in (130, -signal.SIGINT):
        assert err == "gmfloc: error: interrupted\n" and out == ""
    else:  # already reading stdin: the summary, exit 0
        assert rc == 0 and json.loads(out.splitlines()[-1])["summary"]["end"] == "interrupted"


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.01, 0.05, 0.1, 0.2, 0.4, 0.5, 0.6, 0.7, 1.0, 1.2, 1.5,
                                   2.0, 3.0])
def test_ctrl_c_at_many_moments_of_track_start_up(delay):
    test_ctrl_c_during_track_start_up_exits_130_without_a_traceback(delay)


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_track_reading_dev_zero_stays_small_and_stops_on_ctrl_c():
    with open("/dev/zero", "rb") as zero:
        proc = _gmfloc("radio", "track", *FEW, stdin=zero, stdout=subprocess.PIPE)
        time.sleep(6.0)  # start-up, then seconds of reading NUL bytes
        status = Path(f"/proc/{proc.pid}/status")
        rss_kb = next((int(line.split()[1]) for line in status.read_text().splitlines()
                       if line.startswith("VmRSS:")), 0) if status.exists() else 0
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()
    assert rss_kb < 1_000_000, rss_kb  # < 1 GB: a line is never held whole
    assert json.loads(out.decode().splitlines()[-1])["summary"]["end"] == "interrupted"


@pytest.mark.parametrize("area", ["0,0,1", "5,0,1,1", "0,0,inf,1", "x"])
@pytest.mark.parametrize("command", ["localize", "evaluate"])
def test_a_bad_area_is_refused(sim_log, tmp_path, command, area):
    out = tmp_path / "out"
    argv = (["radio", "localize", sim_log, "--out", out, *FEW] if command == "localize"
            else ["radio", "evaluate", sim_log, "--out", out, *FEW])
    rc, _, err = run_cli([*argv, "--area", area])
    _one_error_line(rc, err, "--area")
    assert not out.exists()


def test_track_counts_readings_outside_the_valid_range_as_none(monkeypatch):
    from gmfloc.radio.tempering import snr_range

    lo, hi = snr_range()
    if lo <= -900:
        pytest.skip("the model's SNR_RANGE has not landed: the range is the sanity bound")
    rc, rows, _ = _track_stdin(monkeypatch, _row(0.0) + _row(1.0, snr=hi + 1.0))
    assert rc == 0 and rows[1]["measured"] is False
    assert rows[-1]["summary"]["out_of_range"] == 1


def test_a_ctrl_c_while_the_input_decides_the_mode_keeps_what_was_read():
    # the first lines are held until a valid one says one robot or several; a Ctrl-C then
    # (e.g. reading an endless line) is a stop, not a crash: the held lines are kept
    from gmfloc.cli.radio_fusion import decide_tracking

    lines = iter([b"not json\n", b"{\"t\": 0.0\n"])

    def read(size: int) -> bytes:
        got = next(lines, None)
        if got is None:
            raise KeyboardInterrupt
        return got

    held, several, stopped = decide_tracking(read)
    assert stopped and several is None
    assert [text for text, _ in held] == ["not json\n", "{\"t\": 0.0\n"]
    valid = iter([b"{\"t\": 0.0, \"x\": 1.0, \"y\": 2.0, \"snr\": -60.0}\n", b"more\n"])
    held, several, stopped = decide_tracking(lambda size: next(valid))
    assert (several, stopped, len(held)) == (False, False, 1)
