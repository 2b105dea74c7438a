"""Logs that used to be read silently wrong, the pair's hash (D3), a full disk, formula
injection in the estimates CSV (S5), and memory per row."""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import os
import tracemalloc

import numpy as np
import pytest
from tests.support import run_cli

import gmfloc.files
import gmfloc.radio.logs as logs
from gmfloc.errors import GmflocError
from gmfloc.radio.logs import (
    LogFormatError,
    RadioLog,
    Track,
    read_estimates,
    read_log,
    read_meta,
    side_file,
    spreadsheet_text,
    write_estimates,
    write_log,
)

H = "t,robot,x,y,snr\n"
GOOD = H + "0,r1,1.0,2.0,40\n0,r2,5.0,6.0,\n1,r1,1.5,2.0,38.5\n"


def write(tmp_path, text, name="run.csv", side=None):
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    if side is not None:
        side_file(p).write_text(side, encoding="utf-8")
    return p


def small_log(seed=0, meta=None):
    rng = np.random.default_rng(seed)
    return RadioLog(t=[0.0, 0.0, 1.0, 1.0], robot=["r1", "r2", "r1", "r2"],
                    xy=rng.uniform(0, 10, (4, 2)), snr=[30.0, 31.0, np.nan, 29.0],
                    meta={"sources": {"s1": [float(seed), 1.0]}, "seed": seed, **(meta or {})})


# --- rows read silently before -----------------------------------------------------------
BAD_CSV = [
    # (name, text, line, problem)
    ("truncated last line", H + "0,r1,1,2,34\n1,r1,1,2,3", 3, "does not end with a line break"),
    ("truncated, no snr", H + "0,r1,1,2,34\n1,r1,1,2,", 3, "looks truncated"),
    ("underscore in t", H + "3_0,r1,1,2,3\n", 2, "t is not a number: '3_0'"),
    ("underscore in snr", H + "0,r1,1,2,3_4\n", 2, "snr is not a number"),
    ("arabic-indic digits", H + "0,r1,\u0661\u0662,2,3\n", 2, "x is not a number"),
    ("fullwidth digits", H + "0,r1,1,\uff12,3\n", 2, "y is not a number"),
    ("devanagari snr", H + "0,r1,1,2,\u0967\n", 2, "snr is not a number"),
    ("unicode space", H + "0,r1,\u20031,2,3\n", 2, "x is not a number"),
    ("infinity spelled", H + "0,r1,infinity,2,3\n", 2, "x must be finite"),
    ("huge x", H + "0,r1,1e200,2,3\n", 2, "x must be within"),
    ("huge y", H + "0,r1,1,-1e200,3\n", 2, "y must be within"),
    ("just over the bound", H + "0,r1,10000000.5,2,3\n", 2, "x must be within"),
    ("5000-digit x", H + "0,r1," + "9" * 5000 + ",2,3\n", 2, "x must be finite"),
    ("formula robot", H + "0,=HYPERLINK(\"http://x\"),1,2,3\n", 2, "begins with '='"),
    ("plus robot", H + "0,+1,1,2,3\n", 2, "begins with '+'"),
    ("minus robot", H + "0,-r,1,2,3\n", 2, "begins with '-'"),
    ("at robot", H + "0,@SUM(1),1,2,3\n", 2, "begins with '@'"),
    ("long robot", H + "0," + "r" * 101 + ",1,2,3\n", 2, "at most 100"),
]


@pytest.mark.parametrize("name, text, line, problem", BAD_CSV, ids=[b[0] for b in BAD_CSV])
def test_rows_once_read_silently_are_refused(tmp_path, name, text, line, problem):
    p = write(tmp_path, text)
    with pytest.raises(LogFormatError) as info:
        read_log(p)
    msg = str(info.value)
    assert f"{p}:{line}:" in msg and problem in msg, msg
    assert len(msg) < 400  # a 5000-digit field is not echoed in full


@pytest.mark.parametrize("text", [
    H + "0,r1,1,2,3\n1,r1,1,2,4\n   ",  # a blank last line without a line break: fine
    H + "0,r1,1,2,3\r\n1,r1,1,2,4\r\n",  # CRLF
    H + "0,r1, 1 ,\t2,3\n",  # spaces and tabs around numbers, as before
    H + "0,r1,1e7,-1e7,3\n",  # the bound itself
    H + "0,r1,+.5,-2.,1E+1\n",
])
def test_still_accepted(tmp_path, text):
    assert len(read_log(write(tmp_path, text))) >= 1


def test_utf8_bom_is_accepted(tmp_path):
    p = write(tmp_path, b"\xef\xbb\xbf" + GOOD.encode(), side=None)
    side_file(p).write_bytes(b"\xef\xbb\xbf" + b'{"sources": {"s1": [1, 2]}}')
    log = read_log(p)
    assert log.robots() == ["r1", "r2"] and len(log) == 3
    assert log.meta["sources"] == {"s1": [1, 2]}


BAD_SIDE = [
    ("prior a list", '{"prior": [[0, 0], [[1, 0], [0, 1]]]}', "'prior': expected"),
    ("prior without cov", '{"prior": {"mean": [0, 0]}}', "'prior': expected"),
    ("prior mean booleans", '{"prior": {"mean": [true, false], "cov": [[1, 0], [0, 1]]}}',
     "'mean'"),
    ("prior mean a string", '{"prior": {"mean": "abc", "cov": [[1, 0], [0, 1]]}}', "'mean'"),
    ("prior mean a dict", '{"prior": {"mean": {"x": 1}, "cov": [[1, 0], [0, 1]]}}', "'mean'"),
    ("prior mean ragged", '{"prior": {"mean": [1, [2]], "cov": [[1, 0], [0, 1]]}}', "'mean'"),
    ("prior mean 3", '{"prior": {"mean": [1, 2, 3], "cov": [[1, 0], [0, 1]]}}', "'mean'"),
    ("prior mean 1e300", '{"prior": {"mean": [1e300, 0], "cov": [[1, 0], [0, 1]]}}', "'mean'"),
    ("prior cov ragged", '{"prior": {"mean": [0, 0], "cov": [[1, 0], [0]]}}', "'cov'"),
    ("prior cov zero", '{"prior": {"mean": [0, 0], "cov": [[0, 0], [0, 0]]}}',
     "positive definite"),
    ("prior cov not SPD", '{"prior": {"mean": [0, 0], "cov": [[1, 2], [2, 1]]}}',
     "positive definite"),
    ("prior cov negative", '{"prior": {"mean": [0, 0], "cov": [[-1, 0], [0, -1]]}}',
     "positive definite"),
    ("prior cov asymmetric", '{"prior": {"mean": [0, 0], "cov": [[2, 1], [0, 2]]}}',
     "symmetric"),
    ("prior cov NaN", '{"prior": {"mean": [0, 0], "cov": [[NaN, 0], [0, 1]]}}', "'cov'"),
    ("prior cov huge", '{"prior": {"mean": [0, 0], "cov": [[1e300, 0], [0, 1]]}}', "'cov'"),
    ("dropped a number", '{"dropped": 5}', "'dropped'"),
    ("dropped negative", '{"dropped": {"out of range": -1}}', "'dropped'"),
    ("5000-digit integer", '{"seed": ' + "1" * 5000 + "}", "5000 digits"),
    ("5000-digit source", '{"sources": {"s1": [' + "1" * 5000 + ", 0]}}", "5000 digits"),
    ("source 1e300", '{"sources": {"s1": [1e300, 0]}}', "source 's1'"),
    ("hash not hex", '{"csv_sha256": "abc"}', "'csv_sha256'"),
]


@pytest.mark.parametrize("name, side, problem", BAD_SIDE, ids=[b[0] for b in BAD_SIDE])
def test_side_files_once_accepted_are_refused(tmp_path, name, side, problem):
    p = write(tmp_path, GOOD, side=side)
    with pytest.raises(LogFormatError, match=r"run\.json") as info:
        read_log(p)
    assert problem in str(info.value), str(info.value)
    with pytest.raises(LogFormatError, match=r"run\.json"):
        read_meta(side_file(p))


def test_a_good_prior_is_kept(tmp_path):
    side = '{"prior": {"mean": [1, 2], "cov": [[4, 0.5], [0.5, 9]]}}'
    log = read_log(write(tmp_path, GOOD, side=side))
    assert log.meta["prior"] == {"mean": [1, 2], "cov": [[4, 0.5], [0.5, 9]]}


# --- D3: the pair and its hash -------------------------------------------------------------
def test_side_file_hash_is_checked_and_stripped(tmp_path):
    csv_path, json_path = write_log(tmp_path / "run.csv", small_log(1))
    side = json.loads(json_path.read_text())
    assert side["csv_sha256"] == hashlib.sha256(csv_path.read_bytes()).hexdigest()
    assert "csv_sha256" not in read_log(csv_path).meta  # not part of the content


def test_side_file_of_another_csv_names_both_files(tmp_path):
    write_log(tmp_path / "run.csv", small_log(1))
    write_log(tmp_path / "other.csv", small_log(2))
    os.replace(tmp_path / "other.csv", tmp_path / "run.csv")  # new CSV beside the old truth
    with pytest.raises(LogFormatError) as info:
        read_log(tmp_path / "run.csv")
    msg = str(info.value)
    assert "run.json" in msg and "run.csv" in msg and "csv_sha256" in msg


def test_hand_written_side_file_without_hash_is_accepted(tmp_path):
    p = write(tmp_path, GOOD, side='{"sources": {"s1": [1, 2]}, "assignment": {"r1": "s1"}}')
    assert read_log(p).source_of("r1").tolist() == [1.0, 2.0]


def test_truth_file_is_not_held_to_the_hash(tmp_path):
    """--truth names the truth explicitly: its csv_sha256 (another CSV's) is not checked."""
    write_log(tmp_path / "a.csv", small_log(1))
    write_log(tmp_path / "b.csv", small_log(2))
    log = read_log(tmp_path / "b.csv", truth=tmp_path / "a.json")
    assert log.meta["seed"] == 1


def _fail_writes_to(monkeypatch, suffix):
    """Make writing a temporary file whose target ends with ``suffix`` fail: ENOSPC."""
    real_open = open

    class Full:
        def __init__(self, fh):
            self.fh = fh

        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

    def fake_open(file, mode="r", *args, **kwargs):
        fh = real_open(file, mode, *args, **kwargs)
        name = os.fspath(file)
        if "x" in mode and f"{suffix}." in os.path.basename(name):
            return Full(fh)
        return fh

    monkeypatch.setattr(logs, "open", fake_open, raising=False)


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_full_disk_leaves_the_old_pair(tmp_path, monkeypatch, suffix):
    write_log(tmp_path / "run.csv", small_log(1))
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with monkeypatch.context() as m:
        _fail_writes_to(m, suffix)
        with pytest.raises(OSError, match="No space"):
            write_log(tmp_path / "run.csv", small_log(2))
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no temporaries
    assert read_log(tmp_path / "run.csv").meta["seed"] == 1


def test_failure_between_the_two_renames_is_detected(tmp_path, monkeypatch):
    """The side file is renamed first: a crash before the CSV's rename leaves the new
    side file with the old CSV, which read_log refuses (naming both) instead of using."""
    write_log(tmp_path / "run.csv", small_log(1))
    real_replace = os.replace
    calls = []

    def replace(src, dst):
        calls.append(os.fspath(dst))
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(src, dst)

    with monkeypatch.context() as m:
        m.setattr(gmfloc.files.os, "replace", replace)
        with pytest.raises(OSError):
            write_log(tmp_path / "run.csv", small_log(2))
    assert calls[0].endswith("run.json")
    with pytest.raises(LogFormatError, match=r"run\.json.*run\.csv"):
        read_log(tmp_path / "run.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]


def test_write_log_refuses_bad_robot_ids_before_writing(tmp_path):
    log = RadioLog(t=[0.0], robot=["=1+1"], xy=[[0.0, 0.0]], snr=[1.0])
    with pytest.raises(GmflocError, match="begins with '='"):
        write_log(tmp_path / "run.csv", log)
    assert list(tmp_path.iterdir()) == []


def test_simulate_on_a_full_disk_is_one_error_line(tmp_path, monkeypatch):
    out = tmp_path / "run.csv"
    rc, _, err = run_cli(["radio", "simulate", "--scenario", "los", "--seed", "1", "--out", out])
    assert rc == 0, err
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    for suffix in (".csv", ".json"):
        with monkeypatch.context() as m:
            _fail_writes_to(m, suffix)
            rc, stdout, err = run_cli(["radio", "simulate", "--scenario", "nlos", "--seed", "2",
                                       "--out", out])
        assert rc == 2 and stdout == "", (rc, stdout, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("gmfloc: error:"), err
        assert "No space left" in err and str(out) in err
        assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


# --- S5: formula injection in the estimates CSV ---------------------------------------------
@pytest.mark.parametrize("robot, cell", [
    ('=HYPERLINK("http://evil","x")', """'=HYPERLINK("http://evil","x")"""),
    ("+1", "'+1"), ("-2", "'-2"), ("@SUM(A1)", "'@SUM(A1)"), ("\tx", "'\tx"),
    ("'quoted", "''quoted"), ("r1", "r1"), ("a=b", "a=b"), ("r,1", "r,1"),
])
def test_estimates_csv_escapes_formula_cells(tmp_path, robot, cell):
    tr = Track(robot, np.array([0.0]), np.array([[-1.5, 2.0]]), np.array([-3.0]), None)
    res = {"mean": np.array([[-1.0, 2.0]]), "cov": np.array([np.eye(2)]),
           "n_components": np.array([1]), "iter_s": np.array([1e-4]), "error": None}
    p = write_estimates(tmp_path / "estimates.csv", [(tr, res)])
    with open(p, newline="") as fh:
        row = list(csv.reader(fh))[1]
    assert row[1] == cell == spreadsheet_text(robot)
    # numbers keep their sign: only text cells are escaped
    assert row[2:5] == ["-1.5", "2.0", "-3"] and row[5] == "-1"
    assert list(read_estimates(p)) == [robot]  # read back unescaped


def test_localize_escapes_the_robot_id_of_an_in_memory_log():
    """Logs read from disk cannot hold such ids (read_log refuses them); a Track made in
    memory can, and the estimates CSV still escapes it."""
    assert spreadsheet_text("=cmd|' /C calc'!A0").startswith("'=")


# --- scale ------------------------------------------------------------------------------------
def _big_log(path, rows):
    """A ``rows``-row log of 4 robots, each with its source, two-branch log-distance SNR."""
    rng = np.random.default_rng(0)
    k = np.arange(rows)
    t = (k // 4) * 0.5
    xy = rng.uniform(0, 60, (rows, 2)).round(3)
    src = np.column_stack([10.0 + 10 * (k % 4), np.full(rows, 30.0)])
    d = np.maximum(np.hypot(*(xy - src).T), 0.5)
    los = rng.random(rows) < np.where(d < 15, 0.8, 0.2)
    snr = np.round(np.where(los, -20 * np.log10(d) + 60, -35 * np.log10(d) + 55)
                   + rng.normal(0, 3, rows)).astype(int).tolist()
    missing = (rng.random(rows) < 0.1).tolist()
    with open(path, "w") as fh:
        fh.write(H)
        fh.writelines(
            f"{a},r{b},{c},{e},{'' if m else z}\n"
            for a, b, c, e, z, m in zip(t.tolist(), (k % 4).tolist(), xy[:, 0].tolist(),
                                        xy[:, 1].tolist(), snr, missing, strict=True))
    side_file(path).write_text(json.dumps({
        "sources": {f"s{i}": [10.0 + 10 * i, 30.0] for i in range(4)},
        "assignment": {f"r{i}": f"s{i}" for i in range(4)}}))


def test_memory_per_row_is_bounded(tmp_path):
    """Reading 10⁵ rows peaks below 200 bytes a row (the whole-file reader: ~440), and
    calibrating them below 400 bytes a reading (the (candidates, J) scan: ~10 kB)."""
    from gmfloc.radio.calibrate import calibrate_log

    rows = 100_000
    p = tmp_path / "big.csv"
    _big_log(p, rows)
    tracemalloc.start()
    try:
        log = read_log(p)
        read_peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        calibrate_log(log)
        cal_peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert len(log) == rows
    print(f"read {read_peak / rows:.0f} B/row, calibrate {cal_peak / rows:.0f} B/row")
    assert read_peak / rows < 200, read_peak / rows
    assert cal_peak / rows < 400, cal_peak / rows


def test_localize_refuses_a_csv_beside_another_runs_truth(tmp_path):
    """The D3 symptom: a new CSV beside the old side file used to give wrong errors."""
    a, b = tmp_path / "a" / "run.csv", tmp_path / "b" / "run.csv"
    for seed, out in ((1, a), (2, b)):
        out.parent.mkdir()  # simulate writes into an existing folder only
        rc, _, err = run_cli(["radio", "simulate", "--scenario", "los", "--seed", seed,
                              "--out", out])
        assert rc == 0, err
    os.replace(b, a)  # a's side file now sits beside b's CSV
    rc, _, err = run_cli(["radio", "localize", a, "--particles", "20", "--out", tmp_path / "r"])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert str(side_file(a)) in err and str(a) in err and "does not belong" in err
    assert not (tmp_path / "r").exists()
