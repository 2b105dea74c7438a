"""Online tracking: ``gmfloc.radio.tracking.Tracker`` and ``gmfloc radio track`` (JSON lines)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gmfloc.cli.main import main
from gmfloc.errors import GmflocError
from gmfloc.radio.localize import default_area, localize_track, validate_setup
from gmfloc.radio.logs import Track
from gmfloc.radio.sim import load_scenario, simulate
from gmfloc.radio.tracking import (
    MAX_ECHO,
    MAX_LINE_BYTES,
    Tracker,
    TrackEstimate,
    TrackInputError,
    parse_line,
    read_line,
)

N = 150  # particles: small, these tests check plumbing, not accuracy
ROOT = Path(__file__).resolve().parents[2]
OUT_KEYS = {"t", "k", "estimate", "cov", "n_components", "iteration_time_s", "measured"}
SUMMARY_KEYS = {"filter", "inputs", "steps", "readings", "rejected", "iteration_time_s",
                "iteration_time_iqr_s",
                "mean_mixtures", "last", "lines", "end", "recoveries", "out_of_range", "area",
                "warnings"}


@pytest.fixture(scope="module")
def track() -> Track:
    """Robot 1's rows of one simulated nlos run (cut to 80 steps)."""
    log = simulate(load_scenario("nlos"), np.random.default_rng(7)).log
    tr = log.track(log.robots()[0])
    K = 80
    return Track(tr.robot, tr.t[:K], tr.xy[:K], tr.snr[:K], tr.source_xy)


def _rows(tr: Track) -> list[dict]:
    """The track as the JSON objects of the line format (snr null for no reading)."""
    return [
        {"t": float(t), "x": float(x), "y": float(y),
         "snr": float(s) if math.isfinite(s) else None}
        for t, (x, y), s in zip(tr.t, tr.xy, tr.snr, strict=True)
    ]


def _run_tracker(tracker: Tracker, tr: Track) -> list[TrackEstimate]:
    return [tracker.step(t, x, y, s) for t, (x, y), s in zip(tr.t, tr.xy, tr.snr, strict=True)]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _cmd(*extra: str) -> list[str]:
    return [sys.executable, "-m", "gmfloc", "radio", "track", "--particles", str(N), *extra]


# --- the Python API ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["gmf", "pf", "pgm-ds", "ekf"])
def test_tracker_equals_localize_track(track, name):
    """Same prior and generator: the same numbers as localize_track, step by step."""
    prior = (np.array([30.0, 20.0]), np.diag([30.0, 20.0]) ** 2)
    opts = validate_setup([name], N, None)[name]
    area = default_area(track.xy)  # the tracker's own default grows with the path
    ref = localize_track(track, name, N, np.random.default_rng(3), prior, None, opts, area=area)
    tracker = Tracker(name, N, rng=np.random.default_rng(3), prior=prior, area=area)
    got = _run_tracker(tracker, track)
    assert [e.k for e in got] == list(range(1, len(track) + 1))
    np.testing.assert_array_equal(np.array([e.mean for e in got]), ref["mean"])
    np.testing.assert_array_equal(np.array([e.cov for e in got]), ref["cov"])
    np.testing.assert_array_equal([e.n_components for e in got], ref["n_components"])
    np.testing.assert_array_equal([e.measured for e in got], ref["measured"])
    assert all(e.iteration_time_s > 0 for e in got)


def test_generic_tracker_equals_localize_track_once_started(track):
    """``model="generic"``: the filter starts at the fifth reading with the offset centred
    on the first five's median and replays the inputs before it — from then on the same
    numbers as localize_track on unknown_radio(...) with that prior; a junk first reading
    (+60 dB) does not move the centre (the median)."""
    from gmfloc.models import RadioSNR
    from gmfloc.radio.calibrate import (
        GENERIC_MODEL,
        first_readings,
        unknown_radio,
        unknown_radio_prior,
    )

    prior = (np.array([30.0, 20.0]), np.diag([30.0, 20.0]) ** 2)
    model = unknown_radio(RadioSNR(**GENERIC_MODEL))
    opts = validate_setup(["gmf"], N, None, model)["gmf"]
    area = default_area(track.xy)
    first = first_readings(track.snr)
    assert first.size == 5
    ref = localize_track(track, "gmf", N, np.random.default_rng(3),
                         unknown_radio_prior(model, *prior, first), model, opts, area=area)
    tracker = Tracker("gmf", N, model="generic", rng=np.random.default_rng(3), prior=prior,
                      area=area)
    got = _run_tracker(tracker, track)
    start = next(i for i, e in enumerate(got) if e.k > 0)
    assert start == np.flatnonzero(np.isfinite(track.snr))[4]
    np.testing.assert_array_equal(np.array([e.mean for e in got[start:]]), ref["mean"][start:])
    junk = first.copy()
    junk[0] += 60.0  # one junk reading moves the centre by at most the readings' own spread
    shift = (unknown_radio_prior(model, *prior, junk)[0][3]
             - unknown_radio_prior(model, *prior, first)[0][3])
    assert abs(shift) <= np.ptp(first) and abs(shift) < 60.0 / 5


@pytest.mark.parametrize("name", ["gmf", "pf"])
def test_tracker_with_offset_equals_localize_track_with_offset(track, name):
    """estimate_offset: the state (x, y, b), the same numbers as localize_track on
    WithOffset(RadioSNR()) with the extended prior; the offset is reported per step."""
    from gmfloc.models import RadioSNR, WithOffset

    prior = (np.array([30.0, 20.0]), np.diag([30.0, 20.0]) ** 2)
    model = WithOffset(RadioSNR())
    opts = validate_setup([name], N, None, model)[name]
    area = default_area(track.xy)
    ref = localize_track(track, name, N, np.random.default_rng(3), model.prior(*prior, 0.0, 6.0),
                         model, opts, area=area)
    tracker = Tracker(name, N, rng=np.random.default_rng(3), prior=prior, estimate_offset=True,
                      offset_std=6.0, area=area)
    got = _run_tracker(tracker, track)
    np.testing.assert_array_equal(np.array([e.mean for e in got]), ref["mean"])
    np.testing.assert_array_equal(np.array([e.offset_db for e in got]), ref["offset"])
    assert set(got[-1].to_dict()) == OUT_KEYS | {"offset_db"}
    with pytest.raises(GmflocError, match="offset"):
        Tracker(name, N, rng=1, estimate_offset=True, offset_std=-1.0)


def test_tracker_default_prior_is_around_the_first_position(track):
    """No prior: N(p_1, prior_std² I), the rule of prior_for for a log without a prior."""
    for std in (30.0, 12.5):
        prior = (track.xy[0].astype(float), std**2 * np.eye(2))
        opts = validate_setup(["gmf"], N, None)["gmf"]  # the study's defaults, as Tracker's
        area = default_area(track.xy)
        ref = localize_track(track, "gmf", N, np.random.default_rng(5), prior, None, opts,
                             area=area)
        tracker = Tracker("gmf", N, rng=5, prior_std=std, area=area)  # int seed: default_rng
        got = _run_tracker(tracker, track)
        np.testing.assert_array_equal(np.array([e.mean for e in got]), ref["mean"])


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"t": float("nan")}, "t"),
        ({"t": "1.0"}, "t"),
        ({"t": None}, "t"),
        ({"x": True}, "x"),
        ({"x": float("inf")}, "x"),
        ({"y": [1.0]}, "y"),
        ({"y": 10**400}, "y"),
        ({"snr": "NaN"}, "snr"),
        ({"snr": float("-inf")}, "snr"),
        ({"snr": False}, "snr"),
        ({"snr": 1e300}, "snr"),  # finite, but no radio: it would only break the filter
        ({"x": -1e300}, "x"),
        ({"t": 0.5}, "backwards"),
        ({"t": 1e308}, "out of range"),  # would make every later time "go backwards"
        ({"t": -1e11}, "out of range"),
        ({"t": 1.0 + 86_400.0 + 1e-3}, "a jump of"),  # more than a day forward
    ],
)
def test_bad_input_is_refused_and_changes_nothing(track, kwargs, field):
    a = Tracker("gmf", N, rng=1)
    b = Tracker("gmf", N, rng=1)
    for tracker in (a, b):
        tracker.step(0.0, 1.0, 2.0, 40.0)
        tracker.step(1.0, 1.5, 2.0, None)
    row = {"t": 2.0, "x": 1.0, "y": 2.0, "snr": 35.0, **kwargs}
    with pytest.raises(TrackInputError, match=field) as info:
        a.step(**row)
    assert isinstance(info.value, GmflocError) and isinstance(info.value, ValueError)
    assert (a.k, a.last_t, a.rejected) == (2, 1.0, 1)
    ea, eb = a.step(2.0, 2.0, 2.0, 30.0), b.step(2.0, 2.0, 2.0, 30.0)
    assert ea.k == eb.k == 3
    np.testing.assert_array_equal(ea.mean, eb.mean)
    np.testing.assert_array_equal(ea.cov, eb.cov)
    s = a.summary()
    assert (s["inputs"], s["steps"], s["readings"], s["rejected"]) == (4, 3, 2, 1)


def test_no_reading_equal_times_and_numpy_scalars():
    tracker = Tracker("pf", N, rng=2)
    e1 = tracker.step(np.float32(0.0), np.int64(3), 4.0, float("nan"))  # NaN snr: no reading
    e2 = tracker.step(0.0, 3.0, 4.0, np.float64(41.0))  # the same time again is fine
    assert (e1.measured, e2.measured) == (False, True)
    assert (e1.k, e2.k) == (1, 2)
    assert tracker.summary()["readings"] == 1


def test_estimate_is_frozen_and_json_able():
    e = Tracker("gmf", N, rng=4).step(0.0, 10.0, 5.0, 38.0)
    assert e.mean.shape == (2,) and e.cov.shape == (2, 2)
    with pytest.raises(ValueError):
        e.mean[0] = 1.0
    with pytest.raises(AttributeError):
        e.k = 7  # type: ignore[misc]
    d = json.loads(json.dumps(e.to_dict(), allow_nan=False))
    assert set(d) == OUT_KEYS
    assert d["estimate"] == e.mean.tolist() and d["cov"] == e.cov.tolist()
    assert d["k"] == 1 and d["measured"] is True and d["n_components"] == e.n_components


@pytest.mark.parametrize(
    "kwargs",
    [
        {"filter": "nope"},
        {"n_particles": 0},
        {"n_particles": 1},
        {"bogus_option": 1},
        {"prior_std": 0.0},
        {"prior_std": float("nan")},
        {"prior": ([0.0, 0.0, 0.0], np.eye(3))},
        {"prior": ([0.0, 0.0], -np.eye(2))},
        {"rng": "seed"},
        {"model": "3d"},
        {"prior_std": 1e200},
        {"prior_std": 1e-300},
        {"prior": ([1e300, 0.0], np.eye(2))},
        {"prior": ([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]])},
        {"prior": ([0.0, 0.0], np.zeros((2, 2)))},
        {"prior": ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]])},
        {"prior": ([0.0, 0.0], 1e300 * np.eye(2))},
        {"max_gap_s": 0.0},
        {"max_gap_s": float("nan")},
        {"max_gap_s": 1e300},
        {"max_gap_s": True},
        {"estimate_offset": True, "offset_std": 1e200},
    ],
)
def test_bad_settings_fail_at_construction(kwargs):
    if kwargs.get("model") == "3d":
        from gmfloc.models.radio import RadioSNR

        kwargs = {"model": RadioSNR(dim=3)}
    with pytest.raises(GmflocError):
        Tracker(**{"filter": "gmf", "n_particles": N, "rng": 1, **kwargs})


def test_parse_line_and_feed():
    assert parse_line("   \n") is None
    assert parse_line('{"t": 1, "x": 2, "y": 3, "robot": "r1"}\n') == {
        "t": 1, "x": 2, "y": 3, "snr": None, "z": None, "robot": "r1", "source": None}
    for bad, problem in [("nope", "JSON"), ("[1, 2]", "object"), ('{"t": 1, "x": 2}', "'y'"),
                         ("[" * 100_000, "JSON")]:
        with pytest.raises(TrackInputError, match=problem):
            parse_line(bad)
    tracker = Tracker("ekf", rng=None)
    assert tracker.feed("") is None
    assert tracker.feed('{"t": 0, "x": 1, "y": 1, "snr": null}').measured is False
    with pytest.raises(TrackInputError):
        tracker.feed("{")
    s = tracker.summary()
    assert (s["inputs"], s["steps"], s["rejected"], s["readings"]) == (2, 1, 1, 0)
    assert s["iteration_time_s"] is None and s["last"]["k"] == 1


# --- the command: in-process ---------------------------------------------------------
def _track_main(argv: list[str], stdin_text: str) -> tuple[int, list[str], list[str]]:
    out, err = io.StringIO(), io.StringIO()
    old = sys.stdin
    sys.stdin = io.StringIO(stdin_text)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["radio", "track", *argv])
    finally:
        sys.stdin = old
    return rc, out.getvalue().splitlines(), err.getvalue().splitlines()


def _classify(line: str, last_t: float | None) -> str:
    """An independent oracle: 'blank', 'valid' or 'bad' (given the last accepted time)."""
    if not line.strip():
        return "blank"
    try:
        obj = json.loads(line)
    except (ValueError, RecursionError):
        return "bad"
    if not isinstance(obj, dict) or not {"t", "x", "y"} <= set(obj):
        return "bad"

    def real(v):
        return isinstance(v, int | float) and not isinstance(v, bool)

    for key in ("t", "x", "y"):
        v = obj[key]
        if not real(v) or not math.isfinite(float(v)):
            return "bad"
    s = obj.get("snr")
    if s is not None and (not real(s) or math.isinf(float(s))):
        return "bad"
    if last_t is not None and float(obj["t"]) < last_t:
        return "bad"
    return "valid"


_bad_value = st.one_of(
    st.text(max_size=5), st.booleans(), st.none(), st.lists(st.integers(), max_size=2),
    st.sampled_from([float("nan"), float("inf"), "NaN", {}]),
)
_garbage = st.one_of(
    st.text(alphabet=st.characters(blacklist_characters="\n\r"), max_size=30),
    st.dictionaries(st.sampled_from(["t", "x", "y", "snr", "robot"]), _bad_value,
                    max_size=5).map(json.dumps),
    st.builds(lambda t: json.dumps({"t": t, "x": 1.0, "y": 2.0}),
              st.sampled_from([-1.0, 0.5, 3.0])),  # time going backwards, or not
    st.sampled_from(["", "   ", "{", "null", "[]", '{"t": 1, "x": 2}', "NaN"]),
)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, 12), _garbage), max_size=8))
def test_garbage_never_stops_it(track, inserts):
    lines = [json.dumps(r) for r in _rows(track)[:12]]
    for pos, g in sorted(inserts, key=lambda p: -p[0]):
        lines.insert(pos, g)
    expect_out, expect_err, last_t = 0, [], None
    for i, line in enumerate(lines, start=1):
        kind = _classify(line, last_t)
        if kind == "valid":
            expect_out += 1
            last_t = float(json.loads(line)["t"])
        elif kind == "bad":
            expect_err.append(i)
    rc, out, err = _track_main(["--particles", "50", "--filter", "gmf"], "\n".join(lines) + "\n")
    assert rc == 0, err
    assert len(out) == expect_out + 1
    assert [json.loads(o)["k"] for o in out[:-1]] == list(range(1, expect_out + 1))
    summary = json.loads(out[-1])["summary"]
    assert summary["steps"] == expect_out and summary["rejected"] == len(expect_err)
    assert summary["end"] == "eof" and summary["lines"] == len(lines)
    assert [int(e.split()[2].rstrip(":")) for e in err] == expect_err
    assert all(e.startswith("gmfloc: line ") for e in err)


class _NoRead(io.StringIO):
    def readline(self, *args):  # type: ignore[override]
        raise AssertionError("stdin read before the arguments were checked")


@pytest.mark.parametrize(
    "argv",
    [
        ["--filter", "nope"],
        ["--particles", "0"],
        ["--option", "bogus=1"],
        ["--option", "pf.ess_threshold=0.5"],
        ["--option", "mi_bound=nope"],
        ["--model", "/nonexistent/model.json"],
        ["--model", "BADJSON"],
        ["--prior-mean", "1"],
        ["--prior-mean", "1,nan"],
        ["--prior-std", "-3"],
        ["--seed", "-1"],
    ],
)
def test_bad_arguments_exit_2_before_reading(argv, tmp_path):
    if "BADJSON" in argv:
        (tmp_path / "m.json").write_text("{nope")
        argv = [a if a != "BADJSON" else str(tmp_path / "m.json") for a in argv]
    out, err = io.StringIO(), io.StringIO()
    old = sys.stdin
    sys.stdin = _NoRead()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(["radio", "track", *argv])
    finally:
        sys.stdin = old
    lines = err.getvalue().splitlines()
    assert rc == 2 and out.getvalue() == ""
    assert len(lines) == 1 and lines[0].startswith("gmfloc: error: "), lines


def test_model_file_and_prior_mean(track, tmp_path):
    (tmp_path / "model.json").write_text(json.dumps({"model": {"d_th": 10.0, "R_min": 6.0}}))
    text = "".join(json.dumps(r) + "\n" for r in _rows(track)[:10])
    argv = ["--model", str(tmp_path / "model.json"), "--prior-mean", "30,20", "--prior-std",
            "15", "--seed", "9", "--filter", "pf", "--particles", str(N)]
    rc, out, err = _track_main(argv, text)
    assert rc == 0 and err == []
    from gmfloc.models.radio import RadioSNR

    tracker = Tracker("pf", N, model=RadioSNR(d_th=10.0, R_min=6.0),
                      rng=np.random.default_rng(9),
                      prior=(np.array([30.0, 20.0]), 15.0**2 * np.eye(2)))
    ref = _run_tracker(tracker, Track("r", track.t[:10], track.xy[:10], track.snr[:10]))
    assert [json.loads(o)["estimate"] for o in out[:-1]] == [e.mean.tolist() for e in ref]


def test_a_failing_filter_ends_with_the_summary_and_exit_1(monkeypatch):
    calls = []

    def boom(self, t, x, y, snr=None, z=None):
        calls.append(t)
        raise FloatingPointError("overflow in the update")

    monkeypatch.setattr(Tracker, "step", boom)
    rc, out, err = _track_main(["--filter", "ekf"], '{"t": 0, "x": 0, "y": 0}\n' * 3)
    assert rc == 1 and calls == [0]
    assert err == ["gmfloc: error: line 1: the ekf filter failed: overflow in the update"]
    assert json.loads(out[-1])["summary"]["end"] == "error"


# --- the command: a real process ------------------------------------------------------
def test_command_streams_one_line_per_valid_input(track):
    rows = _rows(track)[:30]
    good = [json.dumps(r).encode() for r in rows]
    bad = {
        3: b"this is not json",
        6: json.dumps({"t": 99.0, "x": 1.0}).encode(),  # missing y
        9: b'{"t": 99.0, "x": "NaN", "y": 1.0}',  # NaN as a string
        12: json.dumps({**rows[0], "t": -5.0}).encode(),  # time going backwards
        15: json.dumps({**rows[5], "snr": "41"}).encode(),  # snr a string
        18: b"\xff\xfe not utf-8",
        21: b"[1, 2, 3]",
    }
    lines: list[bytes] = []
    it = iter(good)
    bad_numbers = []
    while len(lines) < len(good) + len(bad):
        n = len(lines) + 1
        if n in bad:
            lines.append(bad[n])
            bad_numbers.append(n)
        else:
            lines.append(next(it))
    lines.insert(1, b"")  # a blank line: no output, no error, but it is a line
    bad_numbers = [n + 1 for n in bad_numbers]
    proc = subprocess.run(_cmd("--seed", "4"), input=b"\n".join(lines) + b"\n",
                          capture_output=True, timeout=120, env=_env(), check=False)
    assert proc.returncode == 0, proc.stderr.decode()
    out = proc.stdout.decode().splitlines()
    err = proc.stderr.decode().splitlines()
    assert len(out) == len(good) + 1
    outs = [json.loads(o) for o in out[:-1]]
    assert all(set(o) == OUT_KEYS for o in outs)
    assert [o["t"] for o in outs] == [r["t"] for r in rows]
    assert [o["measured"] for o in outs] == [r["snr"] is not None for r in rows]
    assert [int(e.split()[2].rstrip(":")) for e in err] == bad_numbers, err
    assert "backwards" in err[3] and "snr" in err[4] and "'y'" in err[1]
    summary = json.loads(out[-1])["summary"]
    assert set(summary) == SUMMARY_KEYS
    assert summary["steps"] == len(good) and summary["rejected"] == len(bad)
    assert summary["lines"] == len(lines) and summary["end"] == "eof"
    assert summary["last"] == outs[-1]
    times = [o["iteration_time_s"] for o in outs if o["measured"]]
    assert summary["iteration_time_s"] == pytest.approx(float(np.median(times)))
    q75, q25 = np.percentile(times, [75, 25])
    assert summary["iteration_time_iqr_s"] == pytest.approx(q75 - q25)
    # the same numbers as the Python API with default_rng(seed) and the default prior
    ref = _run_tracker(Tracker("gmf", N, rng=np.random.default_rng(4)),
                       Track("r", track.t[:30], track.xy[:30], track.snr[:30]))
    assert [o["estimate"] for o in outs] == [e.mean.tolist() for e in ref]
    assert [o["cov"] for o in outs] == [e.cov.tolist() for e in ref]


def test_sigint_prints_the_summary_and_exits_0(track):
    proc = subprocess.Popen(_cmd(), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env())
    try:
        assert proc.stdin is not None and proc.stdout is not None
        for r in _rows(track)[:3]:
            proc.stdin.write((json.dumps(r) + "\n").encode())
            proc.stdin.flush()
            got = json.loads(proc.stdout.readline())  # answered before the next input
            assert got["t"] == r["t"]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err.decode()
    lines = out.decode().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])["summary"]
    assert summary["end"] == "interrupted" and summary["steps"] == 3
    assert err.decode() == ""


# --- hostile streams: bounded memory, bounded messages, bounded times --------------------
def test_read_line_refuses_an_over_long_line_without_holding_it():
    chunks = []

    def reader(data: bytes):
        stream = io.BytesIO(data)

        def readline(size):
            piece = stream.readline(size)
            chunks.append(len(piece))
            return piece
        return readline

    line = b'{"t": 0, "x": 1, "y": 2}\n'
    readline = reader(b"x" * (3 * MAX_LINE_BYTES + 5) + b"\n" + line + b"y" * 10)
    assert read_line(readline) == (None, 3 * MAX_LINE_BYTES + 6)
    assert max(chunks) <= MAX_LINE_BYTES + 1  # never more than a line's worth at once
    assert read_line(readline) == (line.decode(), len(line))
    assert read_line(readline) == ("y" * 10, 10)  # the last line needs no newline
    assert read_line(readline) == ("", 0)
    exact = b"z" * MAX_LINE_BYTES + b"\n"  # exactly at the limit: accepted
    assert read_line(reader(exact)) == (exact.decode(), len(exact))
    # no newline at all (``< /dev/zero``): read to the end in pieces, then refused
    assert read_line(reader(b"\0" * (5 * MAX_LINE_BYTES))) == (None, 5 * MAX_LINE_BYTES)
    assert read_line(io.StringIO("text\n").readline) == ("text\n", 5)  # a text stream
    assert read_line(reader(b"\xff\xfe{}\n"))[0] == "\ufffd\ufffd{}\n"


def test_refused_values_are_echoed_cut_short():
    tracker = Tracker("gmf", N, rng=1, warm_up=False)
    for row in ({"t": 0, "x": "a" * 10_000_000, "y": 0}, {"t": 0, "x": 0, "y": [1] * 10**6},
                {"t": 0, "x": 0, "y": 0, "snr": "s" * 10**6}):
        with pytest.raises(TrackInputError) as info:
            tracker.feed(json.dumps(row))
        assert len(str(info.value)) < MAX_ECHO + 100, len(str(info.value))
    assert tracker.rejected == 3


def test_max_gap_is_configurable_and_none_is_no_limit():
    t = Tracker("gmf", N, rng=1, warm_up=False, max_gap_s=10.0)
    t.step(0.0, 1.0, 2.0)
    with pytest.raises(TrackInputError, match=r"a jump of 10\.5 s forward"):
        t.step(10.5, 1.0, 2.0)
    assert t.step(10.0, 1.0, 2.0).k == 2
    free = Tracker("gmf", N, rng=1, warm_up=False, max_gap_s=None)
    free.step(-1e10, 1.0, 2.0)
    assert free.step(1e10, 1.0, 2.0).k == 2  # the whole range of t in one jump
    assert free.refuse("too long").args == ("too long",) and free.rejected == 1


@pytest.mark.parametrize(("change", "needle"), [
    ("far", "out of range"),
    ("loud", "out of range"),
    ("silent", "no readings"),
    (([1e300, 0.0], np.eye(2)), "prior mean"),
    (([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]]), "positive definite"),
    (([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]]), "symmetric"),
    (([0.0, 0.0], 1e-300 * np.eye(2)), "variances"),
    (([0.0, 0.0], np.eye(3)), "prior"),
    (([0.0, 0.0],), "prior"),
])
def test_localize_track_refuses_absurd_tracks_and_priors(track, change, needle):
    xy, snr = track.xy.copy(), track.snr.copy()
    prior = ([30.0, 17.0], 100.0 * np.eye(2))
    if change == "far":
        xy[5] = [1e200, 0.0]
    elif change == "loud":
        snr[np.flatnonzero(np.isfinite(snr))[0]] = 1e300
    elif change == "silent":
        snr[:] = np.nan
    else:
        prior = change
    bad = Track(track.robot, track.t, xy, snr, track.source_xy)
    with pytest.raises(GmflocError, match=needle):
        localize_track(bad, "gmf", N, np.random.default_rng(0), prior)



def test_a_refused_first_line_does_not_choose_several_robots(track):
    """A line that will be refused (t not a number) names a robot: the first *valid*
    line decides, so the output stays one robot's (found by the property test above)."""
    from gmfloc.radio.tracking import names_robot, parse_line

    assert names_robot(parse_line('{"t": null, "x": "", "y": "", "robot": ""}')) is None
    assert names_robot(parse_line('{"t": true, "x": 1, "y": 2, "robot": "a"}')) is None
    assert names_robot(parse_line('{"t": 1, "x": 1, "y": 2}')) is False
    assert names_robot(parse_line('{"t": 1, "x": 1, "y": 2, "robot": "a"}')) is True
    assert names_robot(parse_line('{"t": 1, "x": 1, "y": 2, "source": "s"}')) is True
    lines = ['{"t": null, "x": "", "y": "", "snr": null, "robot": ""}',
             *[json.dumps(r) for r in _rows(track)[:5]]]
    rc, out, err = _track_main(["--particles", "50"], "\n".join(lines) + "\n")
    assert rc == 0 and len(out) == 6 and len(err) == 1
    assert "source" not in json.loads(out[0]) and json.loads(out[-1])["summary"]["steps"] == 5
    rc, out, _ = _track_main(["--particles", "50"], "\n".join(
        ['{"t": 0, "x": 1, "y": 2, "snr": -50, "robot": "r1"}', *lines]) + "\n")
    assert rc == 0 and json.loads(out[0])["source"] is not None  # a valid line naming one
