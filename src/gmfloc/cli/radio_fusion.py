"""``gmfloc radio localize LOG --fuse`` and the several-robots path of ``gmfloc radio track``.

``--fuse`` localises each source with one filter fed by every (selected) robot's
readings of it (:func:`gmfloc.radio.fusion.localize_joint`) instead of one robot per
source; ``track`` switches to :class:`gmfloc.radio.multi_tracking.MultiTracker` when its
first valid input names a ``robot`` or a ``source`` (lines it will refuse do not decide),
and prints one line per applied step of
any source (``"source"`` first).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gmfloc.cli.common import UsageError, print_error, write_text
from gmfloc.errors import GmflocError

__all__ = ["error_texts", "localize_fused", "track_loop", "write_localization"]


def localize_fused(args: argparse.Namespace, log: Any, model: Any, options: dict[str, Any],
                   area: Any, robots: Sequence[str] | None,
                   wrap: Callable[[Any, list, list], tuple[Any, list]],
                   warnings: Sequence[str] = ()) -> int:
    """``localize --fuse``: every source of ``log`` (``robots``: only their readings)
    from all its robots' tracks; writes ``estimates.csv`` (with a ``source`` column: each
    row the joint estimate after its step) and ``summary.json`` (``{"sources": {id:
    {...}}, "warnings"}``). ``wrap(model, priors, tracks)`` extends the model and priors
    (offset, slope; ``tracks``: each prior's tracks); ``warnings`` go into the summary."""
    import numpy as np

    from gmfloc.radio.fusion import localize_joint, rows_of_steps
    from gmfloc.radio.localize import area_for, prior_for, summarize_localization, track_rng
    from gmfloc.radio.logs import Track

    out = Path(args.out)
    units = []
    try:
        for sid in log.source_ids():
            tracks = [tr for tr in log.tracks_of(sid) if robots is None or tr.robot in robots]
            if not tracks:
                continue
            xy = np.concatenate([tr.xy for tr in tracks])
            everyone = Track("all", np.zeros(len(xy)), xy, np.zeros(len(xy)))
            units.append((sid, tracks, prior_for(log, tracks[0], args.prior_std),
                          area_for(log, everyone, area)))
        if not units:
            raise GmflocError(f"{args.log}: no source is heard by the robots selected")
        model, priors = wrap(model, [u[2] for u in units], [u[1] for u in units])
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    per: dict[str, Any] = {}
    rows = []
    for (sid, tracks, _, box), prior in zip(units, priors, strict=True):
        try:
            res = localize_joint(tracks, args.filter, args.particles,
                                 track_rng(args.seed, "source", sid), prior, model, options,
                                 area=box, recovery=not args.no_recovery,
                                 tempering=not args.no_tempering)
        except GmflocError as exc:
            raise UsageError(f"{args.log}: source {sid!r}: {exc}") from None
        per[sid] = {"filter": args.filter, "robots": res["robots"],
                    "max_readings_per_step": int(res["readings"].max(initial=0)),
                    "late": res["late"], **summarize_localization(res)}
        for tr in tracks:  # each row: the joint estimate after the step it belongs to
            i = np.maximum(rows_of_steps(res["t"], tr.t), 0)
            err = None if tr.source_xy is None else np.linalg.norm(
                res["mean"][i] - tr.source_xy[None, :2], axis=1)
            rows.append((tr, {"mean": res["mean"][i], "cov": res["cov"][i], "error": err,
                              "n_components": res["n_components"][i],
                              "iter_s": res["iter_s"][i]}))
    summary = {"fusion": "joint", "sources": per, "warnings": list(warnings)}
    if not write_localization(out, rows, summary, with_source=True):
        return 2
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    for sid, s in per.items():
        e, fe = error_texts(s)
        print(f"{sid}: joint of {','.join(s['robots'])}: {args.filter} N={args.particles}, "
              f"{s['steps']} steps (up to {s['max_readings_per_step']} readings each), mean "
              f"error {e}, final error {fe}, final estimate ({s['final_estimate'][0]:.2f}, "
              f"{s['final_estimate'][1]:.2f}), {s['recoveries']} recoveries")
    return 0


def write_localization(out: Path, rows: Any, summary: dict[str, Any],
                       with_source: bool = False) -> bool:
    """``localize``'s files in ``out``: ``estimates.csv`` of ``rows`` ((track, result)
    pairs) and ``summary.json``; ``False`` (after one error line) when they cannot be
    written."""
    from gmfloc.radio.logs import write_estimates

    try:
        out.mkdir(parents=True, exist_ok=True)
        write_estimates(out / "estimates.csv", rows, with_source=with_source)
        write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    except OSError as exc:
        print_error(f"cannot write results to {str(out)!r}: {exc}")
        return False
    return True


def error_texts(summary: dict[str, Any]) -> tuple[str, str]:
    """The mean and final errors of a localisation summary as text (``"unknown"``
    without the truth)."""
    return tuple("unknown" if summary[k] is None else f"{summary[k]:.2f} m"  # type: ignore
                 for k in ("mean_error_m", "final_error_m"))


def decide_tracking(read: Callable[[int], bytes | str]) -> tuple[list[tuple[str | None, int]],
                                                             bool | None, bool]:
    """``(held, several, stopped)``: the ``track`` input's first lines, read (``read`` a
    ``readline``) until the first valid one decides
    (:func:`gmfloc.radio.tracking.names_robot`: one naming a robot or a source makes it
    several robots' tracking, one joint filter per source) — at most
    :data:`~gmfloc.radio.tracking.DECIDE_WITHIN` lines, or the end of the input — and
    whether a Ctrl-C came meanwhile (``stopped``: the run then ends as one interrupted in
    :func:`track_loop` does, after the held lines, with its summary)."""
    from gmfloc.radio.tracking import (
        DECIDE_WITHIN,
        TrackInputError,
        names_robot,
        parse_line,
        read_line,
    )

    held: list[tuple[str | None, int]] = []
    several = None
    try:
        while several is None and len(held) < DECIDE_WITHIN:
            line, size = read_line(read)
            held.append((line, size))
            if not size:
                break
            if line is not None and line.strip():
                try:
                    several = names_robot(parse_line(line))
                except TrackInputError:
                    pass
    except KeyboardInterrupt:
        return held, several, True
    return held, several, False


def track_loop(tracker: Any, lines: Callable[[], tuple[int, str | None, int]],
               refused: Callable[[int, Exception], None], out: Any,
               fail: Callable[[int, Exception], None],
               decorate: Callable[[dict], dict] | None = None,
               on_estimate: Callable[[str, Any], None] | None = None) -> tuple[str, int, int]:
    """The ``track`` loop over a :class:`~gmfloc.radio.tracking.Tracker` or a
    :class:`~gmfloc.radio.multi_tracking.MultiTracker`: ``lines()`` gives ``(line number,
    text or None (too long), size)`` (size 0: the end); each result of ``tracker.feed``
    (an estimate, or a list of applied steps) is JSON lines on ``out``, and so are the
    steps of ``tracker.flush()`` at the end (a multi-tracker's); ``decorate`` may add to
    each single tracker's estimate line (``next_waypoint``) and ``on_estimate(line,
    estimate)`` sees each of them (the MCAP recorder). A refused line goes to
    ``refused``, a filter failure to ``fail`` and ends the loop. Returns ``(end, status,
    lines)``."""
    from gmfloc.radio.tracking import MAX_LINE_BYTES, TrackInputError

    def emit(result: Any) -> None:
        items = result if isinstance(result, list) else (
            [] if result is None else [result.to_dict()])
        if decorate is not None and not isinstance(result, list):
            items = [decorate(item) for item in items]
        for item in items:
            out.write(json.dumps(item, allow_nan=False) + "\n")
        if items:
            out.flush()

    lineno, end, status = 0, "eof", 0
    warned = 0
    try:
        while True:
            lineno, line, size = lines()
            if not size:
                break
            if line is None:
                refused(lineno, tracker.refuse(f"longer than {MAX_LINE_BYTES} bytes ({size} "
                                               "bytes): skipped"))
                continue
            try:
                result = tracker.feed(line)
                emit(result)
                new = getattr(tracker, "warnings", [])[warned:]  # a single tracker's
                for w in new:
                    print(f"gmfloc: warning: {w}", file=sys.stderr, flush=True)
                warned += len(new)
                if on_estimate is not None and result is not None \
                        and not isinstance(result, list):
                    on_estimate(line, result)
            except TrackInputError as exc:
                refused(lineno, exc)
            except (ValueError, ArithmeticError) as exc:  # the filter itself failed
                fail(lineno, exc)
                return "error", 1, lineno
        if hasattr(tracker, "flush"):
            emit(tracker.flush())
    except KeyboardInterrupt:
        end = "interrupted"
    return end, status, lineno
