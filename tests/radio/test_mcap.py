"""``--mcap FILE`` of ``radio localize`` and ``radio track``, read back with the ``mcap``
reader: every channel, its schema, its count and its content."""

from __future__ import annotations

import json
from collections import defaultdict

import numpy as np
import pytest

pytest.importorskip("mcap", reason="the optional extra gmfloc[mcap] is not installed")
pytest.importorskip("mcap_protobuf")
pytest.importorskip("foxglove_schemas_protobuf")

from mcap.reader import make_reader

from gmfloc.filters.base import Mixture
from gmfloc.radio.logs import read_estimates, read_log
from gmfloc.radio.mcap_out import (
    BELIEF_EVERY,
    ELLIPSE_NSIG,
    McapRecorder,
    belief_grid,
    channel_topics,
    iter_messages,
)
from support import run_cli

SCHEMAS = {"pose": "foxglove.PoseInFrame", "reading": "gmfloc.Reading",
           "estimate": "foxglove.PoseInFrame", "ellipse": "foxglove.SceneUpdate",
           "belief": "foxglove.Grid"}


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    d = tmp_path_factory.mktemp("mcap")
    rc, _, err = run_cli(["radio", "simulate", "--scenario", "los", "--seed", "3",
                          "--out", d / "run.csv"])
    assert rc == 0, err
    return d / "run.csv"


def _read(path):
    by_topic = defaultdict(list)
    for topic, schema, t_ns, msg in iter_messages(path):
        by_topic[topic].append((schema, t_ns, msg))
    return by_topic


def _grid(msg):
    assert [f.name for f in msg.fields] == ["density"] and msg.cell_stride == 4
    n = msg.column_count
    d = np.frombuffer(msg.data, dtype="<f4").reshape(-1, n)
    assert msg.row_stride == 4 * n
    return d, msg.cell_size.x * msg.cell_size.y


def test_localize_writes_every_channel_of_every_robot(log, tmp_path):
    path = tmp_path / "run.mcap"
    rc, _, err = run_cli(["radio", "localize", log, "--particles", "200", "--out",
                          tmp_path / "o", "--mcap", path])
    assert rc == 0, err
    # the file is a valid MCAP with a summary section (read by the mcap library's reader)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    radio = read_log(log)
    est = read_estimates(tmp_path / "o" / "estimates.csv")
    robots = radio.robots()
    assert topics == {t for r in robots for t in channel_topics(r)}
    got = _read(path)
    for r in robots:
        tr = radio.track(r)
        K = len(tr)
        t_ns = np.round(tr.t * 1e9).astype(np.int64)
        for kind, schema in SCHEMAS.items():
            msgs = got[f"/gmfloc/{r}/{kind}"]
            assert {s for s, _, _ in msgs} == {schema}, kind
            expected = K if kind != "belief" else len({*range(BELIEF_EVERY, K + 1,
                                                              BELIEF_EVERY), K})
            assert len(msgs) == expected, kind
        pose = np.array([[m.pose.position.x, m.pose.position.y]
                         for _, _, m in got[f"/gmfloc/{r}/pose"]])
        np.testing.assert_array_equal(pose, tr.xy)
        assert [t for _, t, _ in got[f"/gmfloc/{r}/pose"]] == t_ns.tolist()
        readings = [m for _, _, m in got[f"/gmfloc/{r}/reading"]]
        snr = np.array([np.nan if m["snr_db"] is None else m["snr_db"] for m in readings])
        np.testing.assert_array_equal(snr, tr.snr)
        assert [m["measured"] for m in readings] == np.isfinite(tr.snr).tolist()
        mean = np.array([[m.pose.position.x, m.pose.position.y]
                         for _, _, m in got[f"/gmfloc/{r}/estimate"]])
        np.testing.assert_allclose(mean, est[r]["mean"], rtol=1e-5)  # CSV: 6 digits
        # each ellipse: its points at Mahalanobis distance √χ²⁻¹(0.95, 2) of the estimate
        cov = est[r]["cov"]
        for i in (0, K // 2, K - 1):
            line = got[f"/gmfloc/{r}/ellipse"][i][2].entities[0].lines[0]
            assert line.type == 1  # LINE_LOOP
            pts = np.array([[p.x, p.y] for p in line.points]) - mean[i]
            d2 = np.einsum("ij,jk,ik->i", pts, np.linalg.inv(cov[i]), pts)
            np.testing.assert_allclose(d2, ELLIPSE_NSIG**2, rtol=1e-3)
        # belief grids: a density (1/m²) over the search area, most of its mass inside
        for _, _, msg in got[f"/gmfloc/{r}/belief"]:
            d, cell = _grid(msg)
            assert d.shape == (64, 64) and np.all(d >= 0)
            assert 0.5 < float(d.sum()) * cell <= 1.0 + 1e-3


def test_track_writes_every_channel(tmp_path, monkeypatch):
    import io
    import sys

    rows = [{"t": float(k), "x": 1.0 + k, "y": 2.0, "snr": 30.0 - k if k % 3 else None}
            for k in range(12)]
    text = "".join(json.dumps(r) + "\n" for r in rows)
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(text.encode())))
    path = tmp_path / "t.mcap"
    rc, out, err = run_cli(["radio", "track", "--particles", "200", "--mcap", path])
    assert rc == 0, err
    lines = [json.loads(s) for s in out.splitlines()]
    got = _read(path)
    assert set(got) == set(channel_topics("track"))
    assert [len(got[t]) for t in channel_topics("track")] == [12, 12, 12, 12, 2]  # k 10, 12
    np.testing.assert_array_equal(
        [[m.pose.position.x, m.pose.position.y] for _, _, m in got["/gmfloc/track/pose"]],
        [[r["x"], r["y"]] for r in rows])
    assert [m["snr_db"] for _, _, m in got["/gmfloc/track/reading"]] == [r["snr"] for r in rows]
    np.testing.assert_allclose(
        [[m.pose.position.x, m.pose.position.y] for _, _, m in got["/gmfloc/track/estimate"]],
        [line["estimate"] for line in lines[:-1]])


def test_belief_grid_of_particles_and_of_a_gaussian_mixture_integrate_to_one():
    rng = np.random.default_rng(0)
    means = rng.normal(5.0, 1.0, (4000, 2))
    lw = np.full(4000, -np.log(4000))
    box = (-5.0, -5.0, 15.0, 15.0)
    cell = (20 / 64) ** 2
    for mix in (Mixture(lw, means), Mixture(lw, means, np.tile(0.2 * np.eye(2), (4000, 1, 1)))):
        d = belief_grid(mix, box)
        assert d.shape == (64, 64)
        assert float(d.sum()) * cell == pytest.approx(1.0, abs=1e-3)
        i, j = np.unravel_index(np.argmax(d), d.shape)  # the peak near (5, 5)
        assert abs(-5 + (j + 0.5) * 20 / 64 - 5) < 1.0 and abs(-5 + (i + 0.5) * 20 / 64 - 5) < 1.0


def test_bad_mcap_names_are_usage_errors_and_nothing_is_written(log, tmp_path):
    for bad, needle in ((tmp_path / "x.txt", "expected a .mcap"),
                        (tmp_path / "no" / "x.mcap", "does not exist")):
        rc, _, err = run_cli(["radio", "localize", log, "--out", tmp_path / "o",
                                "--mcap", bad])
        assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1
        assert not bad.exists()


def test_an_unfinished_recorder_leaves_no_file(tmp_path):
    path = tmp_path / "x.mcap"
    with pytest.raises(RuntimeError), McapRecorder(path) as rec:
        rec.step("r", 0.0, [0.0, 0.0], 30.0, [1.0, 1.0], np.eye(2))
        raise RuntimeError("the run failed")
    assert not path.exists()
