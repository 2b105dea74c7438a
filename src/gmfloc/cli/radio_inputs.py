"""The inputs of the ``gmfloc radio`` commands and ``gmfloc demo``: their argument
groups (a log, the offset prior, a resumable study) and the readers of what those
arguments name (the ``--model`` file, the log or ROS bag, ``--offset-std``,
``--prior-mean``). Bad input raises :class:`gmfloc.cli.common.UsageError`, or
:class:`gmfloc.errors.GmflocError` from the log readers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

from gmfloc.cli.common import PROG, UsageError, command_line, nonneg_int, split_names
from gmfloc.errors import GmflocError

__all__ = [
    "GENERIC",
    "MODEL_HELP",
    "add_area_arguments",
    "add_log_arguments",
    "add_offset_arguments",
    "add_study_arguments",
    "first_readings_of",
    "generic_flags",
    "load_model",
    "localize_config",
    "offset_std",
    "parse_area",
    "prior_mean",
    "read_radio_log",
    "robot_list",
    "scale_warnings",
    "with_slope",
]


def add_log_arguments(p: argparse.ArgumentParser) -> None:
    """A log to read: the positional ``log`` (CSV or ROS bag) and its options."""
    p.add_argument("log", help="CSV log t,robot,x,y,snr, or a ROS 1/2 bag (with the topics)")
    p.add_argument("--truth", default=None, help="JSON truth file (default: the side file)")
    p.add_argument("--pose-topic", default=None,
                   help="bag: nav_msgs/Odometry or geometry_msgs/PoseStamped topic")
    p.add_argument("--signal-topic", default=None, help="bag: the signal topic")
    p.add_argument("--signal-field", default="data",
                   help="bag: dotted numeric field of the signal message (default: %(default)s)")
    p.add_argument("--sentinel", type=float, action="append", default=[], metavar="VALUE",
                   help="a reading value that means 'no reading', e.g. -101 (repeatable)")


def add_offset_arguments(p: argparse.ArgumentParser) -> None:
    """``--estimate-offset`` and ``--offset-std`` (see :func:`offset_std`)."""
    p.add_argument("--estimate-offset", action="store_true",
                   help="estimate the source's SNR offset online (state x, y, b)")
    p.add_argument("--offset-std", type=float, default=None,
                   help="prior std (dB) of the offset (default: the model file's "
                        "calibration.offset_std_db, else 10)")


def add_area_arguments(p: argparse.ArgumentParser, robust: bool = True) -> None:
    """``--area`` and ``--source-height``; with ``robust`` also ``--estimate-slope``,
    ``--no-recovery`` and ``--no-tempering`` (see :func:`parse_area`)."""
    p.add_argument("--area", default=None, metavar="XMIN,YMIN,XMAX,YMAX",
                   help="the search area (m): the estimate never leaves it (default: the "
                        "log's or scenario's, else the walked path grown by max(20 m, 50 %% "
                        "of its diagonal))")
    p.add_argument("--source-height", type=float, default=None, metavar="METRES",
                   help="the source's height (m): 3-D distances to robot heights (z)")
    if not robust:
        return
    p.add_argument("--estimate-slope", action="store_true",
                   help="estimate the path-loss slope factor online (a state entry)")
    p.add_argument("--no-recovery", action="store_true",
                   help="no divergence detection and recovery")
    p.add_argument("--no-tempering", action="store_true",
                   help="take every reading as independent (rate-dependent results)")


def parse_area(text: str | None) -> list[float] | None:
    """``--area XMIN,YMIN,XMAX,YMAX`` as four floats (``None`` when not given), checked by
    :func:`gmfloc.radio.localize.check_area`; :class:`UsageError` otherwise."""
    from gmfloc.radio.localize import check_area

    if text is None:
        return None
    try:
        return [float(v) for v in check_area([float(v) for v in text.split(",")])]
    except ValueError as exc:  # GmflocError is a ValueError
        raise UsageError(f"--area: expected XMIN,YMIN,XMAX,YMAX (m, XMIN < XMAX, YMIN < "
                         f"YMAX), got {text!r}: {exc}") from None


def add_study_arguments(p: argparse.ArgumentParser, runs: int, out: str | None) -> None:
    """The options of a resumable radio study (``radio bench``, ``demo``): ``runs``
    and ``out`` are the defaults of ``--runs`` and ``--out`` (``None``: required)."""
    from gmfloc.studies.radio import DEFAULT_FILTERS

    p.add_argument("--filters", default=",".join(DEFAULT_FILTERS),
                   help="comma-separated filter names (default: %(default)s)")
    p.add_argument("--particles", type=int, default=3000, help="N (default: %(default)s)")
    p.add_argument("--runs", type=int, default=runs, help="Monte Carlo runs (default: %(default)s)")
    p.add_argument("--seed", type=nonneg_int, default=1, help="master seed")
    p.add_argument("--workers", type=int, default=None, help="processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                   help="a filter option, e.g. gmf.branches=split (repeatable)")
    p.add_argument("--model", default=None, help="JSON file of RadioSNR parameters")
    p.add_argument("--walls", action="store_true",
                   help="the filters' model knows the scenario's walls (gmfloc.models.walls)")
    ckpt = "; finished runs are checkpointed in OUT/.runs/ until the results are written"
    if out is None:  # required unless --resume (checked when run)
        p.add_argument("--out", default=None, help=f"output directory (required){ckpt}")
    else:
        p.add_argument("--out", default=out, help=f"output directory{ckpt} "
                                                  "(default: %(default)s)")
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the interrupted study whose checkpoints are in DIR/.runs/, "
                        "with its saved settings, and write its results to DIR (only "
                        "--workers, --scheduler, --json, --no-progress may be given too)")
    p.add_argument("--json", action="store_true", help="print the JSON report instead")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(_study_parser=p)


#: ``--model generic``: a radio nothing was calibrated on
GENERIC = "generic"
#: ``--model`` of localize and track
MODEL_HELP = ("JSON file of RadioSNR parameters (a model file of 'gmfloc radio calibrate'), "
              "or 'generic': a radio nothing was calibrated on (a -25 dB/decade line whose "
              "offset and slope are estimated online; implies --estimate-offset "
              "--estimate-slope)")


def generic_flags(args: argparse.Namespace) -> None:
    """``--model generic`` estimates the offset and the slope: both flags set."""
    if args.model == GENERIC:
        args.estimate_offset = args.estimate_slope = True


def first_readings_of(*tracks: Any) -> Any:
    """The first readings (dB) of ``tracks`` in time order
    (:func:`gmfloc.radio.calibrate.first_readings`: what ``--model generic`` centres the
    offset's prior on); :class:`GmflocError` when they have none."""
    import numpy as np

    from gmfloc.radio.calibrate import first_readings

    z = first_readings(np.concatenate([tr.snr for tr in tracks]),
                       np.concatenate([tr.t for tr in tracks]))
    if z.size == 0:
        raise GmflocError("no reading at all to centre the offset's prior on")
    return z


def load_model(path: str | None, source_height: float | None = None
               ) -> tuple[Any, dict[str, Any]]:
    """``(RadioSNR model, its parameters)`` of the ``--model`` file ``path`` (a model
    file of ``gmfloc radio calibrate`` or a JSON object of parameters; ``None``: the
    default model, ``{}``; ``"generic"``: :data:`gmfloc.radio.calibrate.GENERIC_MODEL`,
    whose offset and slope the caller puts in the state), with ``source_height`` (m)
    when given. Raises :class:`UsageError`."""
    from gmfloc.models.radio import RadioSNR
    from gmfloc.radio.calibrate import GENERIC_MODEL

    extra = {} if source_height is None else {"source_height": source_height}
    if path == GENERIC:
        params = {**GENERIC_MODEL, **extra}
        try:
            return RadioSNR(**params), params
        except (GmflocError, TypeError) as exc:
            raise UsageError(f"--source-height: {exc}") from None
    if path is None:
        try:
            return RadioSNR(**extra), dict(extra)
        except (GmflocError, TypeError) as exc:
            raise UsageError(f"--source-height: {exc}") from None
    params = _read_json(path)
    if isinstance(params, dict) and isinstance(params.get("model"), dict):
        params = params["model"]
    if not isinstance(params, dict):
        raise UsageError(f"--model: {path!r}: expected a JSON object of model parameters")
    params = {**params, **extra}
    try:
        model = RadioSNR(**params)
    except (GmflocError, TypeError) as exc:
        raise UsageError(f"--model: {path!r}: {exc}") from None
    if model.n != 2:
        raise UsageError(f"--model: {path!r}: dim must be 2 (logs are 2-D), got {model.n}")
    return model, params


def _read_json(path: str) -> Any:
    """The JSON document of the ``--model`` file ``path``, or a :class:`UsageError`
    (unreadable, not UTF-8, not JSON, nested too deeply to parse)."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise UsageError(f"--model: cannot read {path!r}: {exc}") from None
    except ValueError as exc:  # UnicodeDecodeError included
        raise UsageError(f"--model: {path!r} is not valid JSON: {exc}") from None
    except RecursionError:
        raise UsageError(f"--model: {path!r} is not a usable model file (nested too "
                         "deeply)") from None


def _is_bag(path: str) -> bool:
    p = Path(path)
    return p.suffix.lower() in (".bag", ".mcap", ".db3") or p.is_dir()


def read_radio_log(args: argparse.Namespace):
    """The log of ``args.log``: a CSV log, or a ROS bag read with ``--pose-topic`` /
    ``--signal-topic`` / ``--signal-field`` (raises GmflocError)."""
    from gmfloc.radio.logs import read_log

    if args.pose_topic is None and args.signal_topic is None and not _is_bag(args.log):
        log = read_log(args.log, truth=args.truth, sentinels=args.sentinel)
    elif args.pose_topic is None or args.signal_topic is None:
        raise GmflocError(f"{args.log}: a ROS bag needs --pose-topic and --signal-topic")
    else:
        from gmfloc.radio.logs import drop_invalid_readings
        from gmfloc.radio.rosbag import read_bag

        log = read_bag(args.log, pose_topic=args.pose_topic, signal_topic=args.signal_topic,
                       signal_field=args.signal_field, truth=args.truth)
        for why, n in (log.meta.get("dropped_poses") or {}).items():
            print(f"gmfloc: {args.log}: warning: dropped {n} pose(s) {why} (outlying "
                  "stamps)", file=sys.stderr)
        snr, dropped = drop_invalid_readings(log.snr, args.sentinel)
        if dropped:
            meta = {**log.meta, "dropped": {**(log.meta.get("dropped") or {}), **dropped}}
            log = dataclasses.replace(log, snr=snr, meta=meta)  # every other column kept
    dropped = {k: v for k, v in (log.meta.get("dropped") or {}).items() if v}
    if dropped:
        print(f"gmfloc: {args.log}: dropped readings (never used): "
              + ", ".join(f"{k}: {v}" for k, v in dropped.items()), file=sys.stderr)
    return log


def offset_std(args: argparse.Namespace) -> float:
    """``--offset-std``, else the model file's ``calibration.offset_std_db``, else
    :data:`gmfloc.models.offset.DEFAULT_OFFSET_STD` (``--model generic``:
    :data:`gmfloc.radio.calibrate.GENERIC_OFFSET_STD`)."""
    from gmfloc.models.offset import DEFAULT_OFFSET_STD, OFFSET_STD_RANGE
    from gmfloc.radio.calibrate import GENERIC_OFFSET_STD

    lo, hi = OFFSET_STD_RANGE
    if args.offset_std is not None:
        if not (math.isfinite(args.offset_std) and lo <= args.offset_std <= hi):
            raise UsageError(f"--offset-std: expected a number of dB in [{lo:g}, {hi:g}], "
                             f"got {args.offset_std}")
        return float(args.offset_std)
    if args.model == GENERIC:
        return GENERIC_OFFSET_STD
    if args.model is not None:
        doc = _read_json(args.model)  # read by load_model already
        cal = doc.get("calibration") if isinstance(doc, dict) else None
        std = cal.get("offset_std_db") if isinstance(cal, dict) else None
        if isinstance(std, int | float) and not isinstance(std, bool) and math.isfinite(std) \
                and std > 0:
            if std > hi:
                raise UsageError(f"--model: {args.model!r}: calibration.offset_std_db: "
                                 f"expected a number of dB in [{lo:g}, {hi:g}], got {std:g}")
            return max(float(std), 3.0)
    return DEFAULT_OFFSET_STD


def prior_mean(text: str | None) -> list[float] | None:
    """``--prior-mean X,Y`` as ``[x, y]`` (``None`` when not given); ``|X|, |Y| <= 1e7``
    m (:data:`gmfloc.radio.localize.MAX_ABS_POSITION_M`)."""
    from gmfloc.radio.localize import MAX_ABS_POSITION_M

    if text is None:
        return None
    parts = text.split(",")
    try:
        xy = [float(v) for v in parts]
    except ValueError:
        xy = []
    if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
        raise UsageError(f"--prior-mean: expected X,Y (two finite numbers), got {text!r}")
    if max(abs(v) for v in xy) > MAX_ABS_POSITION_M:
        raise UsageError(f"--prior-mean: expected |X|, |Y| <= {MAX_ABS_POSITION_M:g} m, got "
                         f"{text!r}")
    return xy


def robot_list(text: str | None, option: str = "--robot", what: str = "robot ids"
               ) -> list[str] | None:
    """``--robot A,B`` as ``["A", "B"]`` (duplicates dropped); ``None`` when not given
    (every robot). A value that names none (``--robot ',,,'``) is bad input. ``option``
    and ``what`` name another such list (``--sources``, ``--runs``) in the message."""
    if text is None:
        return None
    names = list(dict.fromkeys(split_names(text)))
    if not names:
        raise UsageError(f"{option}: expected comma-separated {what}, got {text!r}")
    return names


def scale_warnings(args: argparse.Namespace, radio: Any, tracks: list, areas: list
                   ) -> list[str]:
    """``["robot 'r1': <warning>", ...]``: :func:`gmfloc.radio.calibrate.scale_warning` of
    each track (the area's diagonal as the farthest distance; the offset's and slope's
    prior std when they are estimated; none for ``--model generic``, which has no scale),
    each also printed on stderr as ``gmfloc: warning: ...``."""
    from gmfloc.models.slope import DEFAULT_SLOPE_STD
    from gmfloc.radio.calibrate import scale_warning

    if args.model == GENERIC:
        return []
    off = offset_std(args) if args.estimate_offset else 0.0
    slope = DEFAULT_SLOPE_STD if args.estimate_slope else 0.0
    out = []
    for tr, box in zip(tracks, areas, strict=True):
        w = scale_warning(radio, tr.snr, math.hypot(box[2] - box[0], box[3] - box[1]), off, slope)
        if w is not None:
            out.append(f"robot {tr.robot!r}: {w}")
            print(f"{PROG}: warning: {args.log}: robot {tr.robot!r}: {w}", file=sys.stderr)
    return out


def with_slope(model: Any, args: argparse.Namespace) -> Any:
    """``--estimate-slope``: ``WithSlope(model)`` (the path-loss slope factor as a state
    entry; ``--estimate-offset`` adds the offset after it)."""
    from gmfloc import models

    cls = getattr(models, "WithSlope", None)
    if cls is None:
        raise UsageError("--estimate-slope: this gmfloc has no WithSlope model")
    return cls(model)


def localize_config(args: argparse.Namespace, argv: list[str], options: Any) -> dict[str, Any]:
    """What ``summary.json`` of ``localize`` records of the run: filter, N (``None`` for
    the deterministic EKF / UKF), seed, the filter's resolved options, the model file,
    gmfloc's version and the command line."""
    from gmfloc import __version__
    from gmfloc.filters import is_deterministic

    as_dict = getattr(options, "as_dict", None)
    return {
        "filter": args.filter,
        "particles": None if is_deterministic(args.filter) else args.particles,
        "seed": args.seed,
        "options": as_dict() if as_dict else dict(options),
        "model": args.model,
        "estimate_offset": bool(args.estimate_offset),
        "gmfloc_version": __version__,
        "command": command_line(argv),
    }
