"""``--mcap FILE`` of ``gmfloc radio localize`` and ``gmfloc radio track``: the run as MCAP
with Foxglove schemas (:mod:`gmfloc.radio.mcap_out`: robot poses, readings, estimates,
95 % ellipses and belief grids), for replay in Foxglove beside the robot's own bag.

The file is checked (a ``.mcap`` name in an existing folder, the optional extra
installed) before the run starts, and written when it ends.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from gmfloc.cli.common import UsageError
from gmfloc.errors import GmflocError

__all__ = [
    "TRACK_ROBOT",
    "TrackRecorder",
    "add_mcap_argument",
    "belief_steps",
    "open_recorder",
    "record_localization",
]

#: the robot id of ``gmfloc radio track``'s topics (its input lines name no robot)
TRACK_ROBOT = "track"


def add_mcap_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mcap", default=None, metavar="FILE",
        help="also write the run as MCAP (Foxglove schemas: robot poses, readings, "
             "estimates, 95%% ellipses, belief grids; needs gmfloc[mcap])")


def open_recorder(args: argparse.Namespace) -> Any:
    """The :class:`~gmfloc.radio.mcap_out.McapRecorder` of ``--mcap`` (``None`` without
    it); a bad file name or a missing extra is a usage error, before the run."""
    if getattr(args, "mcap", None) is None:
        return None
    from gmfloc.radio.mcap_out import McapRecorder

    try:
        return McapRecorder(args.mcap)
    except GmflocError as exc:
        raise UsageError(str(exc)) from None


def belief_steps(recorder: Any, n_steps: int) -> list[int]:
    """The 1-based steps of a ``n_steps``-step track whose belief is recorded."""
    if recorder is None:
        return []
    return sorted({k for k in range(1, n_steps + 1) if recorder.wants_belief(k)} | {n_steps})


def record_localization(recorder: Any, tracks: Sequence[Any], results: Sequence[dict],
                        heights: Sequence[Any] | None = None) -> None:
    """Every step of every robot's :func:`~gmfloc.radio.localize.localize_track` result
    (run with ``capture_steps=belief_steps(...)``), then the file."""
    import numpy as np

    for j, (tr, res) in enumerate(zip(tracks, results, strict=True)):
        z = None if heights is None else heights[j]
        for i in range(len(tr)):
            pos = tr.xy[i] if z is None else np.append(tr.xy[i], z[i])
            recorder.step(tr.robot, float(tr.t[i]), pos, float(tr.snr[i]), res["mean"][i],
                          res["cov"][i])
            belief = res["beliefs"].get(i + 1)
            if belief is not None:
                recorder.belief(tr.robot, float(tr.t[i]), belief, res["area"])
    recorder.close()


class TrackRecorder:
    """``gmfloc radio track --mcap``: each accepted input as it comes, the last belief at
    the end (:meth:`finish`)."""

    def __init__(self, recorder: Any, tracker: Any) -> None:
        self.recorder, self.tracker = recorder, tracker

    def step(self, line: str, est: Any) -> None:
        from gmfloc.radio.tracking import parse_line

        row = parse_line(line) or {}
        pos = [row["x"], row["y"]] + ([row["z"]] if row.get("z") is not None else [])
        snr = row.get("snr") if est.measured else None
        self.recorder.step(TRACK_ROBOT, est.t, pos, snr, est.mean, est.cov)
        if self.recorder.wants_belief(est.k):
            self._belief(est.t)

    def _belief(self, t: float) -> None:
        box = self.tracker.guard.area
        if box is not None:
            self.recorder.belief(TRACK_ROBOT, t, self.tracker.filter.belief, box)

    def finish(self) -> None:
        last = self.tracker.last
        if last is not None and not self.recorder.wants_belief(last.k):
            self._belief(last.t)
        self.recorder.close()
