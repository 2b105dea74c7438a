"""Radio logs: CSV + JSON side file round trip, strict reading, atomic writing, estimates."""

from __future__ import annotations

import functools
import hashlib
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gmfloc.errors import GmflocError
from gmfloc.radio.logs import (
    COLUMNS,
    LogFormatError,
    RadioLog,
    Track,
    read_log,
    side_file,
    write_log,
)

META = {
    "sources": {"s1": [41.0, 12.5], "s2": [8.0, 33.0, 1.5]},
    "assignment": {"r1": "s1", "r2": "s2"},
    "scenario": {"name": "los", "walls": [[0, 0, 1, 1]]},
    "seed": 1,
}


def sample_log(meta=META):
    # r2 appears first: robots() keeps the order of first appearance, not sorted order
    return RadioLog(
        t=[0.0, 0.0, 1.0, 1.0, 2.0, 2.5, 3.0],
        robot=["r2", "r1", "r2", "r1", "r2", "r1", "r1"],
        xy=[[2.1, 3.05], [2.52, 2.11], [0.1 + 0.2, -1e-7], [3.0, 3.0], [1e5, -4.25],
            [7.0, 8.0], [7.5, 8.5]],
        snr=[41.0, np.nan, 39.5, 20.0, np.nan, -3.0, 1 / 3],
        meta=meta,
    )


def write_text(tmp_path, text, name="run.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


GOOD = "t,robot,x,y,snr\n0,r1,1.0,2.0,40\n0,r2,5.0,6.0,\n1,r1,1.5,2.0,38.5\n"


# --- round trip ------------------------------------------------------------------------
def test_write_read_round_trip(tmp_path):
    log = sample_log()
    csv_path, json_path = write_log(tmp_path / "run.csv", log)
    assert csv_path == tmp_path / "run.csv" and json_path == tmp_path / "run.json"
    assert side_file(csv_path) == json_path
    back = read_log(csv_path)
    assert np.array_equal(back.t, log.t)
    assert list(back.robot) == list(log.robot)
    assert np.array_equal(back.xy, log.xy)  # exact: repr() of every float
    assert np.array_equal(back.snr, log.snr, equal_nan=True)
    assert np.array_equal(np.isnan(back.snr), [False, True, False, False, True, False, False])
    assert back.meta == json.loads(json.dumps(META))
    assert len(back) == 7


def test_csv_text_header_and_empty_snr(tmp_path):
    write_log(tmp_path / "run.csv", sample_log())
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert lines[0] == "t,robot,x,y,snr" and ",".join(COLUMNS) == lines[0]
    assert len(lines) == 8
    assert lines[1] == "0,r2,2.1,3.05,41"
    assert lines[2] == "0,r1,2.52,2.11,"  # NaN snr: an empty field
    assert lines[5].endswith(",")
    assert all(line.count(",") == 4 for line in lines)
    side = json.loads((tmp_path / "run.json").read_text())
    digest = side.pop("csv_sha256")  # the pair's hash (D3)
    assert digest == hashlib.sha256((tmp_path / "run.csv").read_bytes()).hexdigest()
    assert side == json.loads(json.dumps(META))


def test_numpy_meta_is_written_as_json(tmp_path):
    meta = {"sources": {"s1": np.array([1.5, 2.5])}, "seed": np.int64(3)}
    write_log(tmp_path / "run.csv", sample_log(meta))
    back = read_log(tmp_path / "run.csv")
    assert back.meta == {"sources": {"s1": [1.5, 2.5]}, "seed": 3}
    assert np.array_equal(back.source_of("r1"), [1.5, 2.5])  # one source, no assignment


def test_track_robots_and_source_of(tmp_path):
    write_log(tmp_path / "run.csv", sample_log())
    log = read_log(tmp_path / "run.csv")
    assert log.robots() == ["r2", "r1"]
    tr = log.track("r1")
    assert isinstance(tr, Track) and tr.robot == "r1" and len(tr) == 4
    assert np.array_equal(tr.t, [0.0, 1.0, 2.5, 3.0])
    assert np.array_equal(tr.xy, [[2.52, 2.11], [3.0, 3.0], [7.0, 8.0], [7.5, 8.5]])
    assert tr.n_readings == 3
    assert np.array_equal(tr.source_xy, [41.0, 12.5])
    assert np.array_equal(log.source_of("r2"), [8.0, 33.0])  # a 3-D source: its x, y
    assert log.source_of("r9") is None  # two sources, no assignment for r9
    with pytest.raises(GmflocError, match="r9"):
        log.track("r9")


def test_source_of_without_assignment():
    base = dict(t=[0.0], robot=["r1"], xy=[[0.0, 0.0]], snr=[1.0])
    one = RadioLog(**base, meta={"sources": {"only": [3.0, 4.0]}})
    assert np.array_equal(one.source_of("r1"), [3.0, 4.0])
    assert np.array_equal(one.source_of("anyone"), [3.0, 4.0])
    two = RadioLog(**base, meta={"sources": {"a": [1.0, 1.0], "b": [2.0, 2.0]}})
    assert two.source_of("r1") is None
    dangling = RadioLog(**base, meta={"sources": {"a": [1.0, 1.0]}, "assignment": {"r1": "zz"}})
    assert dangling.source_of("r1") is None  # assigned to an unknown source
    assert RadioLog(**base).source_of("r1") is None
    assert RadioLog(**base).track("r1").source_xy is None


def test_read_without_side_file_has_no_truth(tmp_path):
    log = read_log(write_text(tmp_path, GOOD))
    assert log.meta == {} and log.source_of("r1") is None
    assert log.robots() == ["r1", "r2"]
    assert np.array_equal(log.snr, [40.0, np.nan, 38.5], equal_nan=True)


def test_truth_argument_replaces_the_side_file(tmp_path):
    p = write_text(tmp_path, GOOD)
    side_file(p).write_text(json.dumps({"sources": {"a": [1.0, 1.0]}}))
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps({"sources": {"b": [9.0, 8.0]}}))
    assert np.array_equal(read_log(p).source_of("r1"), [1.0, 1.0])
    assert np.array_equal(read_log(p, truth=truth).source_of("r1"), [9.0, 8.0])
    with pytest.raises(LogFormatError, match=r"nope\.json"):
        read_log(p, truth=tmp_path / "nope.json")
    truth.write_text("{not json")
    with pytest.raises(LogFormatError, match=r"truth\.json.*not valid JSON"):
        read_log(p, truth=truth)


def test_blank_lines_are_skipped_and_nan_snr_is_no_reading(tmp_path):
    p = write_text(tmp_path, "t,robot,x,y,snr\n\n0,r1,1,2,nan\n\n1,r1,1,2,30\n")
    log = read_log(p)
    assert len(log) == 2 and math.isnan(log.snr[0]) and log.snr[1] == 30.0


# --- strict reading ------------------------------------------------------------------
H = "t,robot,x,y,snr\n"
BAD_ROWS = [
    ("t,robot,x,y,rssi\n0,r1,1,2,3\n", 1, "header"),
    ("t,robot,x,y\n0,r1,1,2\n", 1, "header"),
    (H + "0,r1,1,2,3\n1,r1,1,2\n", 3, "columns"),
    (H + "0,r1,1,2,3,4\n", 2, "columns"),
    (H + "0,r1,abc,2,3\n", 2, "x is not a number"),
    (H + "0,r1,1,,3\n", 2, "y is not a number"),
    (H + "0,r1,nan,2,3\n", 2, "x must be finite"),
    (H + "0,r1,1,-inf,3\n", 2, "y must be finite"),
    (H + "0,r1,1,2,3\ninf,r1,1,2,3\n", 3, "t must be finite"),
    (H + "zero,r1,1,2,3\n", 2, "t is not a number"),
    (H + "0, ,1,2,3\n", 2, "empty robot id"),
    (H + "0,r1,1,2,loud\n", 2, "snr is not a number"),
    (H + "0,r1,1,2,inf\n", 2, "snr must be finite"),
    # r2's t = 0.5 after r1's t = 1 is fine; r1 going from 1 back to 0.9 is not
    (H + "0,r1,1,2,3\n1,r1,1,2,3\n0.5,r2,1,2,3\n2,r2,1,2,3\n0.9,r1,1,2,3\n", 6, "backwards"),
    (H + "0,r1,1,2,3\n\n\nx,r1,1,2,3\n", 5, "t is not a number"),  # blank lines counted
]


@pytest.mark.parametrize("text, line, problem", BAD_ROWS)
def test_malformed_rows_name_file_line_and_problem(tmp_path, text, line, problem):
    p = write_text(tmp_path, text)
    with pytest.raises(LogFormatError) as info:
        read_log(p)
    msg = str(info.value)
    assert f"{p}:{line}:" in msg and problem in msg
    assert isinstance(info.value, GmflocError) and isinstance(info.value, ValueError)


def test_backwards_time_names_the_robot(tmp_path):
    p = write_text(tmp_path, H + "0,r1,1,2,3\n1,r1,1,2,3\n0.5,r2,1,2,3\n0.9,r1,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"'r1'.*0\.9 after 1\.0"):
        read_log(p)
    # equal times are not going backwards
    assert len(read_log(write_text(tmp_path, H + "1,r1,1,2,3\n1,r1,1,2,4\n", "eq.csv"))) == 2


@pytest.mark.parametrize(
    "text, problem",
    [("", "empty file"), (H, "no data rows"), (H + "\n\n", "no data rows")],
)
def test_empty_and_header_only(tmp_path, text, problem):
    p = write_text(tmp_path, text)
    with pytest.raises(LogFormatError, match=problem) as info:
        read_log(p)
    assert str(p) in str(info.value)


def test_missing_or_unreadable_file(tmp_path):
    with pytest.raises(LogFormatError, match="cannot read") as info:
        read_log(tmp_path / "absent.csv")
    assert "absent.csv" in str(info.value)
    with pytest.raises(LogFormatError, match="cannot read"):
        read_log(tmp_path)  # a directory
    p = tmp_path / "latin1.csv"
    p.write_bytes(H.encode() + b"0,r\xe9,1,2,3\n")
    with pytest.raises(LogFormatError, match=r"latin1\.csv"):
        read_log(p)


@pytest.mark.parametrize(
    "side, problem",
    [
        ("{not json", "not valid JSON"),
        ("\xff", "not valid JSON"),
        ("[1, 2]", "JSON object"),
        ('{"sources": [[1, 2]]}', "'sources' must map"),
        ('{"sources": {"s1": [1]}}', "source 's1'"),
        ('{"sources": {"s1": [1, 2, 3, 4]}}', "source 's1'"),
        ('{"sources": {"s1": [1, "a"]}}', "source 's1'"),
        ('{"sources": {"s1": [NaN, 1]}}', "source 's1'"),
        ('{"sources": {"s1": {"x": 1, "y": 2}}}', "source 's1'"),
        ('{"sources": {}, "assignment": ["r1", "s1"]}', "'assignment' must map"),
    ],
)
def test_bad_side_file(tmp_path, side, problem):
    p = write_text(tmp_path, GOOD)
    side_file(p).write_text(side, encoding="utf-8")
    with pytest.raises(LogFormatError, match=problem) as info:
        read_log(p)
    assert "run.json" in str(info.value)


def test_side_file_that_is_a_directory(tmp_path):
    p = write_text(tmp_path, GOOD)
    side_file(p).mkdir()
    with pytest.raises(LogFormatError, match=r"run\.json"):
        read_log(p)


# --- defects found by these tests (fixed in io.py) ------------------------------------------
def test_huge_field_is_a_log_format_error(tmp_path):
    p = write_text(tmp_path, H + "0," + "r" * 200_000 + ",1,2,3\n")
    with pytest.raises(LogFormatError, match=r"run\.csv"):
        read_log(p)


def test_deeply_nested_side_file_is_a_log_format_error(tmp_path):
    p = write_text(tmp_path, GOOD)
    side_file(p).write_text('{"scenario": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(LogFormatError, match=r"run\.json"):
        read_log(p)


def test_malformed_assignment_value_is_rejected_or_harmless(tmp_path):
    p = write_text(tmp_path, GOOD)
    side_file(p).write_text('{"sources": {"s1": [1, 2]}, "assignment": {"r1": ["s1"]}}')
    try:
        log = read_log(p)
    except LogFormatError:
        return  # rejected when read: fine
    log.track("r1")  # must not raise TypeError


def test_boolean_source_coordinates_are_rejected(tmp_path):
    p = write_text(tmp_path, GOOD)
    side_file(p).write_text('{"sources": {"s1": [true, false]}}')
    with pytest.raises(LogFormatError, match="source 's1'"):
        read_log(p)


def test_line_number_counts_physical_lines(tmp_path):
    p = write_text(tmp_path, H + '0,r1,"1",2,3\n\n1,r2,abc,2,3\n')  # bad x on line 4
    with pytest.raises(LogFormatError, match=":4: x is not a number"):
        read_log(p)
    # a field spanning lines 2-3: no number contains a line break (the strict grammar)
    p = write_text(tmp_path, H + '0,r1,"1\n",2,3\n1,r2,abc,2,3\n')
    with pytest.raises(LogFormatError, match=r":3: x is not a number: '1\\n'"):
        read_log(p)
    p = write_text(tmp_path, H + '0,"r\n1",1,2,3\n')  # a robot id spanning lines 2-3
    with pytest.raises(LogFormatError, match=r":3: robot id .* control characters"):
        read_log(p)


def test_nul_in_robot_id_is_rejected_or_kept(tmp_path):
    p = write_text(tmp_path, H + "0,\x00,1,2,3\n1,r1\x00,1,2,3\n0.5,r1,1,2,3\n")
    try:
        log = read_log(p)
    except LogFormatError:
        return  # rejected: fine
    assert "" not in log.robots() and len(log.robots()) == 3, log.robots()


def test_non_json_meta_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="meta"):
        write_log(tmp_path / "run.csv", sample_log({"when": object()}))


# --- fuzzing: read_log raises LogFormatError or nothing ------------------------------------
def read_or_format_error(data: bytes, side: bytes | None = None):
    """read_log on a file holding ``data``; a RadioLog, None for a LogFormatError, and a
    test failure for any other exception."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "run.csv"
        p.write_bytes(data)
        if side is not None:
            side_file(p).write_bytes(side)
        try:
            return read_log(p)
        except LogFormatError:
            return None
        except Exception as exc:  # pragma: no cover - the failure being looked for
            pytest.fail(f"read_log raised {type(exc).__name__}: {exc!r} on {data[:200]!r}")


FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FIELD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-3, 3).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "r1", "r2", " r1 ", '"r2"', '"', "1e999",
                     "abc", "1_0", "\xa0", "é"]),
    st.text(alphabet=st.sampled_from(list('0123456789.-+e,"\n\r rnaifNA\tx\xa0é')), max_size=6),
)
NUM = st.floats(-1e6, 1e6, allow_nan=False).map(repr)


@st.composite
def csv_like_logs(draw):
    """Mostly valid rows (t = row index, sometimes 2 s back), some with one field replaced
    by garbage or an extra field, sometimes no header."""
    lines = [",".join(COLUMNS)] if draw(st.integers(0, 9)) else []
    for i in range(draw(st.integers(0, 8))):
        t = i - draw(st.sampled_from([0, 0, 0, 0, 0, 2]))
        snr = draw(st.one_of(st.just(""), NUM))
        fields = [str(t), draw(st.sampled_from(["r1", "r2", " r3 "])), draw(NUM), draw(NUM), snr]
        mutation = draw(st.one_of(st.none(), st.none(), st.tuples(st.integers(0, 5), FIELD)))
        if mutation is not None:
            j, garbage = mutation
            fields[j : j + 1] = [garbage]  # j = 5: an extra sixth field
        lines.append(",".join(fields))
        if draw(st.integers(0, 9)) == 0:
            lines.append("")
    return "\n".join(lines) + draw(st.sampled_from(["", "\n", "\r\n"]))


@FUZZ
@given(csv_like_logs())
def test_fuzz_csv_like_rows(text):
    out = read_or_format_error(text.encode())
    if out is not None:  # whatever is read obeys the format's rules
        assert text.startswith(",".join(COLUMNS)) and len(out) >= 1
        assert np.all(np.isfinite(out.t)) and np.all(np.isfinite(out.xy))
        assert not np.any(np.isinf(out.snr))
        for r in out.robots():
            assert r and r.strip() == r
            assert np.all(np.diff(out.track(r).t) >= 0)


@functools.cache
def valid_text() -> str:
    with tempfile.TemporaryDirectory() as d:
        write_log(Path(d) / "run.csv", sample_log({}))
        return (Path(d) / "run.csv").read_text()


@FUZZ
@given(st.data())
def test_fuzz_truncated_valid_log(data):
    text = valid_text()
    cut = data.draw(st.integers(0, len(text)))
    out = read_or_format_error(text[:cut].encode())
    full = sample_log({})
    if cut <= text.index("\n") + 4:  # the header and at most "0,r" of the first row
        assert out is None
    if out is not None:
        # a prefix of the rows; every row but the last one read exactly
        n = len(out)
        assert n <= len(full)
        assert list(out.robot[: n - 1]) == list(full.robot[: n - 1])
        assert np.array_equal(out.xy[: n - 1], full.xy[: n - 1])
    if cut == len(text):
        assert out is not None and len(out) == len(full)


@FUZZ
@given(st.binary(max_size=300) | st.text(max_size=200).map(str.encode))
def test_fuzz_side_file(side):
    out = read_or_format_error(GOOD.encode(), side)
    assert out is None or isinstance(out.meta, dict)


# --- atomic writing --------------------------------------------------------------------
def test_write_leaves_no_temporary_files_and_replaces(tmp_path):
    write_log(tmp_path / "run.csv", sample_log())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]
    write_log(tmp_path / "run.csv", sample_log({"seed": 2}))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]
    assert read_log(tmp_path / "run.csv").meta == {"seed": 2}


def test_write_into_missing_directory_fails_and_leaves_nothing(tmp_path):
    target = tmp_path / "no" / "such" / "dir" / "run.csv"
    with pytest.raises((OSError, GmflocError)):
        write_log(target, sample_log())
    assert list(tmp_path.iterdir()) == []


def test_failed_write_cleans_its_temporary_file(tmp_path):
    (tmp_path / "run.json").mkdir()  # the side file cannot be replaced
    with pytest.raises(OSError, match="directory"):
        write_log(tmp_path / "run.csv", sample_log())
    names = sorted(p.name for p in tmp_path.iterdir())
    # refused before anything is written: no CSV without its side file
    assert names == ["run.json"] and (tmp_path / "run.json").is_dir()
    assert not any(p.name.endswith(".tmp") for p in tmp_path.rglob("*"))


def test_unserialisable_meta_writes_nothing(tmp_path):
    with pytest.raises((TypeError, ValueError)):
        write_log(tmp_path / "run.csv", sample_log({"when": object()}))
    assert list(tmp_path.iterdir()) == []


def test_invalid_readings_are_dropped_and_counted(tmp_path):
    """A logger's sentinel (declared) and absurd values become 'no reading', counted."""
    from gmfloc.radio.logs import read_log

    p = tmp_path / "run.csv"
    p.write_text("t,robot,x,y,snr\n0,r1,0,0,-101\n1,r1,1,0,-60\n2,r1,2,0,1e6\n3,r1,3,0,\n"
                 "4,r1,4,0,-101\n")
    log = read_log(p, sentinels=[-101])
    assert np.isnan(log.snr[[0, 2, 3, 4]]).all() and log.snr[1] == -60
    assert log.meta["dropped"] == {"sentinel -101": 2, "out of range": 1}
    plain = read_log(p)  # no sentinel declared: -101 is a (weak) reading
    assert plain.snr[0] == -101 and plain.meta["dropped"] == {"out of range": 1}


# --- the estimates CSV -------------------------------------------------------------------
def _estimates_result(K, with_error=True):
    k = np.arange(K, dtype=float)
    return {
        "mean": np.column_stack([1.0 + k / 3, -2.0 - k]),
        "cov": np.array([[[4.0 + i, 0.25], [0.25, 9.0]] for i in range(K)]),
        "n_components": np.arange(K) + 1,
        "iter_s": 1e-4 * (k + 1),
        "error": 0.5 + k if with_error else None,
    }


def test_estimates_csv_format_and_round_trip(tmp_path):
    from gmfloc.radio.logs import ESTIMATE_COLUMNS, read_estimates, write_estimates

    a = Track("r1", np.array([0.0, 1.0]), np.array([[2.1, 3.0], [2.5, 3.25]]),
              np.array([41.0, np.nan]), None)
    b = Track("r0", np.array([0.5]), np.array([[0.1 + 0.2, -1.0]]), np.array([-3.5]), None)
    path = write_estimates(tmp_path / "est.csv", [(a, _estimates_result(2)),
                                                  (b, _estimates_result(1, False))])
    assert path == tmp_path / "est.csv"
    assert path.read_text(encoding="utf-8") == (
        ",".join(ESTIMATE_COLUMNS) + "\n"
        "0.0,r1,2.1,3.0,41,1,-2,4,0.25,9,1,0.0001,0.5\n"
        "1.0,r1,2.5,3.25,,1.33333,-3,5,0.25,9,2,0.0002,1.5\n"
        "0.5,r0,0.30000000000000004,-1.0,-3.5,1,-2,4,0.25,9,1,0.0001,\n"
    )
    back = read_estimates(path)
    assert list(back) == ["r1", "r0"]
    np.testing.assert_array_equal(back["r1"]["snr"], [41.0, np.nan])
    np.testing.assert_array_equal(back["r1"]["xy"], a.xy)
    np.testing.assert_allclose(back["r1"]["mean"], _estimates_result(2)["mean"], rtol=1e-5)
    np.testing.assert_array_equal(back["r1"]["cov"], _estimates_result(2)["cov"])
    np.testing.assert_array_equal(back["r1"]["n_components"], [1, 2])
    np.testing.assert_array_equal(back["r1"]["error_m"], [0.5, 1.5])
    assert back["r0"]["error_m"] is None
    assert back["r0"]["xy"][0, 0] == 0.1 + 0.2  # positions are not rounded


def test_read_estimates_refuses_other_files(tmp_path):
    from gmfloc.radio.logs import read_estimates

    with pytest.raises(LogFormatError, match="header"):
        read_estimates(write_text(tmp_path, GOOD))
    p = write_text(tmp_path, "t,robot,x,y,snr,est_x,est_y,cov_xx,cov_xy,cov_yy,n_components,"
                   "iteration_time_s,error_m\n0,r1,1,2\n", "e.csv")
    with pytest.raises(LogFormatError, match="line 2"):
        read_estimates(p)


# --- the receiver's height (the optional z column) --------------------------------------
def test_z_column_round_trip_and_track_positions(tmp_path):
    log = sample_log()
    z = [10.0, 0.25, 12.5, 0.0, -3.0, 1e-3, 1 / 3]
    with_z = RadioLog(log.t, log.robot, log.xy, log.snr, log.meta, z=z)
    path, _ = write_log(tmp_path / "run.csv", with_z)
    assert path.read_text().splitlines()[0] == "t,robot,x,y,z,snr"
    assert path.read_text().splitlines()[1] == "0,r2,2.1,3.05,10.0,41"
    back = read_log(path)
    assert np.array_equal(back.z, z) and np.array_equal(back.xy, log.xy)
    assert np.array_equal(back.snr, log.snr, equal_nan=True)
    tr = back.track("r1")
    np.testing.assert_array_equal(tr.z, [0.25, 0.0, 1e-3, 1 / 3])
    assert tr.positions.shape == (4, 3)
    np.testing.assert_array_equal(tr.positions[:, 2], tr.z)
    # without the column: no z, positions are the plane's
    plain = read_log(write_log(tmp_path / "plain.csv", log)[0])
    assert plain.z is None and plain.track("r1").z is None
    tr1 = plain.track("r1")
    assert tr1.positions is tr1.xy
    assert (tmp_path / "plain.csv").read_text().splitlines()[0] == ",".join(COLUMNS)


@pytest.mark.parametrize(("text", "problem"), [
    ("t,robot,x,y,z,snr\n0,r1,1,2,abc,40\n", "z is not a number"),
    ("t,robot,x,y,z,snr\n0,r1,1,2,nan,40\n", "z must be finite"),
    ("t,robot,x,y,z,snr\n0,r1,1,2,2e7,40\n", "z must be within"),
    ("t,robot,x,y,z,snr\n0,r1,1,2,40\n", "expected 6 columns"),
    ("t,robot,x,y,snr\n0,r1,1,2,3,40\n", "expected 5 columns"),
    ("t,robot,x,y,snr,z\n0,r1,1,2,40,3\n", "expected the header"),
])
def test_bad_z_rows_name_the_problem(tmp_path, text, problem):
    with pytest.raises(LogFormatError, match=problem):
        read_log(write_text(tmp_path, text))


def test_z_log_read_in_chunks_and_the_careful_path_agree(tmp_path):
    rows = "".join(f"{k},r1,{k * 0.5},1.0,{k % 7}.5,{30 - k % 11}\n" for k in range(40000))
    fast = read_log(write_text(tmp_path, "t,robot,x,y,z,snr\n" + rows, "a.csv"))
    assert fast.z.shape == (40000,) and fast.z[8] == 1.5
    careful = read_log(write_text(tmp_path, "t,robot,x,y,z,snr\n" + rows.replace(
        "0,r1,0.0,1.0,0.5,30\n", "0,r1, 0.0,1.0,0.5,30\n"), "b.csv"))
    np.testing.assert_array_equal(fast.z, careful.z)


def test_radio_log_checks_z():
    log = sample_log()
    with pytest.raises(GmflocError, match="z"):
        RadioLog(log.t, log.robot, log.xy, log.snr, z=[1.0, 2.0])
    with pytest.raises(GmflocError, match="z"):
        RadioLog(log.t, log.robot, log.xy, log.snr, z=[np.nan] * 7)
