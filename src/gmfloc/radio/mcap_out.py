"""MCAP out: a localisation run as a file that Foxglove replays beside a robot's own bag.

``gmfloc radio localize … --mcap FILE`` and ``gmfloc radio track --mcap FILE`` write,
per robot ``R`` (topic names with the robot id as given), at the time ``t`` of each
step (``log_time = publish_time = round(t · 10⁹)`` ns, the log's own clock):

============================  ===========================  ====================================
topic                         schema (encoding)            content
============================  ===========================  ====================================
``/gmfloc/R/pose``            ``foxglove.PoseInFrame``     the robot's position (x, y[, z]) m
``/gmfloc/R/reading``         ``gmfloc.Reading`` (JSON)    ``{"t", "snr_db", "measured"}``;
                                                           ``snr_db`` ``null`` without a reading
``/gmfloc/R/estimate``        ``foxglove.PoseInFrame``     the source estimate ``ŝ_k`` (x, y) m
``/gmfloc/R/ellipse``         ``foxglove.SceneUpdate``     the 95 % ellipse of ``N(ŝ_k, P̂_k)``:
                                                           ``(x−ŝ)ᵀP̂⁻¹(x−ŝ) = χ²⁻¹(0.95, 2)``
                                                           = 5.991, a closed line of 64 points
``/gmfloc/R/belief``          ``foxglove.Grid``            the belief's x, y density (1/m²,
                                                           one ``float32`` field ``density``)
                                                           on a square grid over the search
                                                           area, every ``belief_every`` steps
                                                           and at the last step
============================  ===========================  ====================================

All in the frame ``frame_id`` (default ``"map"``: the log's local metres), orientation the
identity. The belief grid of a Gaussian mixture (GMF, PGM, EKF, UKF) is its density
(:func:`gmfloc.radio.plots.beliefs.density_grid`); that of a particle filter the weighted
histogram of its particles divided by the cell area. The file is written through
:func:`gmfloc.files.atomic_write` when the run ends (complete or not at all).

Needs the optional extra ``mcap`` (``pip install 'gmfloc[mcap]'``: ``mcap``,
``mcap-protobuf-support`` and ``foxglove-schemas-protobuf``); without it
:class:`McapRecorder` raises a one-line :class:`~gmfloc.errors.GmflocError` naming it.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gmfloc.errors import GmflocError
from gmfloc.files import atomic_write, check_target
from gmfloc.filters.base import Mixture

__all__ = [
    "BELIEF_CELLS",
    "BELIEF_EVERY",
    "ELLIPSE_NSIG",
    "READING_SCHEMA",
    "McapRecorder",
    "belief_grid",
    "channel_topics",
    "iter_messages",
]

#: √χ²⁻¹(0.95, 2) = √(−2 ln 0.05): the 95 % ellipse of a 2-D Gaussian, in σ
ELLIPSE_NSIG = math.sqrt(-2.0 * math.log(0.05))
#: cells per side of the belief grid
BELIEF_CELLS = 64
#: a belief grid every this many steps (and at the last one)
BELIEF_EVERY = 10

#: the JSON schema of ``/gmfloc/R/reading``
READING_SCHEMA = {
    "title": "gmfloc.Reading",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "time (s)"},
        "snr_db": {"type": ["number", "null"], "description": "SNR (dB); null: no reading"},
        "measured": {"type": "boolean"},
    },
}

_KINDS = ("pose", "reading", "estimate", "ellipse", "belief")


def channel_topics(robot: str) -> list[str]:
    """The five topics written for ``robot`` (module docstring)."""
    return [f"/gmfloc/{robot}/{kind}" for kind in _KINDS]


def _modules() -> dict[str, Any]:
    try:
        from foxglove_schemas_protobuf import (
            Grid_pb2,
            PackedElementField_pb2,
            PoseInFrame_pb2,
            SceneUpdate_pb2,
        )
        from mcap.writer import Writer
        from mcap_protobuf.schema import register_schema
    except ImportError:
        raise GmflocError(
            "--mcap: needs the optional packages mcap, mcap-protobuf-support and "
            "foxglove-schemas-protobuf (pip install 'gmfloc[mcap]')"
        ) from None
    return {"Grid": Grid_pb2.Grid, "Field": PackedElementField_pb2.PackedElementField,
            "PoseInFrame": PoseInFrame_pb2.PoseInFrame,
            "SceneUpdate": SceneUpdate_pb2.SceneUpdate, "Writer": Writer,
            "register_schema": register_schema}


def belief_grid(mixture: Mixture, box: ArrayLike, n: int = BELIEF_CELLS) -> NDArray:
    """``(n, n)`` density (1/m²) of ``mixture``'s x, y marginal at the centres of an
    ``n × n`` grid over ``box`` ``(xmin, ymin, xmax, ymax)`` (row ``i`` at the ``i``-th
    y from ``ymin``): a Gaussian mixture's density, or a particle set's weighted
    histogram over the cell area (particles outside ``box`` are not counted)."""
    xmin, ymin, xmax, ymax = (float(v) for v in np.asarray(box, dtype=float).reshape(4))
    if mixture.covs is not None:
        from gmfloc.radio.plots.beliefs import density_grid

        cov2 = np.ascontiguousarray(mixture.covs[:, :2, :2])
        mix2 = Mixture(mixture.log_w, np.ascontiguousarray(mixture.means[:, :2]), cov2)
        return density_grid(mix2, (xmin, ymin, xmax, ymax), n)[2]
    w = np.exp(mixture.log_w - np.max(mixture.log_w))
    w = w / w.sum()
    hist, _, _ = np.histogram2d(mixture.means[:, 1], mixture.means[:, 0], bins=n,
                                range=[[ymin, ymax], [xmin, xmax]], weights=w)
    return hist / (((xmax - xmin) / n) * ((ymax - ymin) / n))


class McapRecorder:
    """Collects a run's steps and writes them to ``path`` as MCAP (module docstring).

    Use as a context manager, or call :meth:`close`; the file appears (atomically) when
    it is closed without an error (after an error, nothing is written). ``counts`` the
    messages written per topic.
    """

    def __init__(self, path: str | Path, *, frame_id: str = "map",
                 belief_every: int = BELIEF_EVERY, belief_cells: int = BELIEF_CELLS) -> None:
        self._m = _modules()
        self.path = Path(path)
        if self.path.suffix.lower() != ".mcap":
            raise GmflocError(f"--mcap: expected a .mcap file name, got {str(path)!r}")
        if not self.path.parent.is_dir():
            raise GmflocError(f"--mcap: the folder {str(self.path.parent)!r} does not exist")
        self.frame_id = frame_id
        self.belief_every = int(belief_every)
        self.belief_cells = int(belief_cells)
        check_target(self.path)  # refuse a non-regular file before the run, not after
        self._buf = io.BytesIO()  # written out atomically by close()
        self._w = self._m["Writer"](self._buf)
        self._w.start(profile="", library="gmfloc")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._closed = False

    # --- channels ------------------------------------------------------------------
    def _channel(self, topic: str, message_class: Any | None) -> int:
        if topic in self._channels:
            return self._channels[topic]
        if message_class is None:  # the JSON reading
            key = "gmfloc.Reading"
            if key not in self._schemas:
                self._schemas[key] = self._w.register_schema(
                    key, "jsonschema", json.dumps(READING_SCHEMA).encode())
            enc = "json"
        else:
            key = message_class.DESCRIPTOR.full_name
            if key not in self._schemas:
                self._schemas[key] = self._m["register_schema"](self._w, message_class)
            enc = "protobuf"
        cid = self._w.register_channel(topic=topic, message_encoding=enc,
                                       schema_id=self._schemas[key])
        self._channels[topic] = cid
        return cid

    def _write(self, topic: str, t_ns: int, data: bytes, message_class: Any | None) -> None:
        cid = self._channel(topic, message_class)
        seq = self.counts.get(topic, 0)
        self._w.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, data=data,
                            sequence=seq)
        self.counts[topic] = seq + 1

    def _pose(self, t_ns: int, xyz: NDArray) -> Any:
        msg = self._m["PoseInFrame"]()
        msg.timestamp.FromNanoseconds(t_ns)
        msg.frame_id = self.frame_id
        msg.pose.position.x, msg.pose.position.y = float(xyz[0]), float(xyz[1])
        msg.pose.position.z = float(xyz[2]) if xyz.size > 2 else 0.0
        msg.pose.orientation.w = 1.0
        return msg

    # --- one step --------------------------------------------------------------------
    def wants_belief(self, k: int) -> bool:
        """Whether step ``k`` (1-based) gets a belief grid (every ``belief_every`` steps;
        the caller adds the last step's)."""
        return k % self.belief_every == 0

    def step(self, robot: str, t: float, position: ArrayLike, snr: float | None,
             mean: ArrayLike, cov: ArrayLike) -> None:
        """One step of ``robot`` at time ``t`` s: the robot at ``position`` (x, y[, z]) m,
        reading ``snr`` dB (``None`` or NaN: none), estimate ``mean`` (2,) m and ``cov``
        (2, 2) m² (pose, reading, estimate and ellipse channels)."""
        from gmfloc.radio.plots.style import cov_ellipse

        t_ns = self._time(t)
        base = f"/gmfloc/{robot}"
        pos = np.asarray(position, dtype=float).reshape(-1)
        m = np.asarray(mean, dtype=float).reshape(-1)[:2]
        P = np.asarray(cov, dtype=float)[:2, :2]
        self._write(f"{base}/pose", t_ns, self._pose(t_ns, pos).SerializeToString(),
                    self._m["PoseInFrame"])
        ok = snr is not None and math.isfinite(float(snr))
        reading = {"t": float(t), "snr_db": float(snr) if ok else None, "measured": ok}
        self._write(f"{base}/reading", t_ns, json.dumps(reading).encode(), None)
        self._write(f"{base}/estimate", t_ns, self._pose(t_ns, m).SerializeToString(),
                    self._m["PoseInFrame"])
        self._write(f"{base}/ellipse", t_ns, self._ellipse(t_ns, robot, m, P, cov_ellipse),
                    self._m["SceneUpdate"])

    def belief(self, robot: str, t: float, mixture: Mixture, box: ArrayLike) -> None:
        """The belief grid of ``robot`` at time ``t`` s: ``mixture``'s x, y density over
        ``box`` ``(xmin, ymin, xmax, ymax)`` m (:func:`belief_grid`)."""
        t_ns = self._time(t)
        self._write(f"/gmfloc/{robot}/belief", t_ns, self._grid(t_ns, mixture, box),
                    self._m["Grid"])

    def _time(self, t: float) -> int:
        if self._closed:
            raise GmflocError("McapRecorder: already closed")
        return max(0, round(float(t) * 1e9))

    def _ellipse(self, t_ns: int, robot: str, m: NDArray, P: NDArray, cov_ellipse) -> bytes:
        upd = self._m["SceneUpdate"]()
        ent = upd.entities.add()
        ent.timestamp.FromNanoseconds(t_ns)
        ent.frame_id, ent.id = self.frame_id, f"{robot}/ellipse95"
        line = ent.lines.add()
        line.type = 1  # LINE_LOOP
        line.thickness, line.scale_invariant = 2.0, True
        line.pose.orientation.w = 1.0
        line.color.r, line.color.g, line.color.b, line.color.a = 0.85, 0.1, 0.1, 1.0
        pts = cov_ellipse(m, P, ELLIPSE_NSIG, 65)[:-1]  # closed by LINE_LOOP
        for x, y in pts:
            p = line.points.add()
            p.x, p.y = float(x), float(y)
        return upd.SerializeToString()

    def _grid(self, t_ns: int, belief: Mixture, box: ArrayLike) -> bytes:
        n = self.belief_cells
        xmin, ymin, xmax, ymax = (float(v) for v in np.asarray(box, dtype=float).reshape(4))
        dens = belief_grid(belief, (xmin, ymin, xmax, ymax), n).astype("<f4")
        g = self._m["Grid"]()
        g.timestamp.FromNanoseconds(t_ns)
        g.frame_id = self.frame_id
        g.pose.position.x, g.pose.position.y = xmin, ymin  # the grid's corner (cell 0, 0)
        g.pose.orientation.w = 1.0
        g.column_count = n
        g.cell_size.x, g.cell_size.y = (xmax - xmin) / n, (ymax - ymin) / n
        g.cell_stride, g.row_stride = 4, 4 * n
        f = g.fields.add()
        f.name, f.offset, f.type = "density", 0, self._m["Field"].FLOAT32
        g.data = dens.tobytes()
        return g.SerializeToString()

    # --- the file --------------------------------------------------------------------
    def close(self, ok: bool = True) -> None:
        """Finish the file; it replaces ``path`` when ``ok`` (else it is removed)."""
        if self._closed:
            return
        self._closed = True
        if ok:
            self._w.finish()
            data = self._buf.getvalue()
            atomic_write(self.path, lambda fh: fh.write(data))
        self._buf = io.BytesIO()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(ok=exc_type is None)


def iter_messages(path: str | Path) -> Iterator[tuple[str, str, int, Any]]:
    """``(topic, schema name, log_time ns, decoded message)`` of every message in ``path``
    (protobuf decoded to its class, JSON to a ``dict``), in log-time order."""
    _modules()
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                yield channel.topic, schema.name, message.log_time, json.loads(message.data)
            else:
                dec = DecoderFactory().decoder_for(channel.message_encoding, schema)
                yield channel.topic, schema.name, message.log_time, dec(message.data)
