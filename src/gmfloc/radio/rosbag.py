"""ROS 1 and ROS 2 bags → :class:`~gmfloc.radio.logs.RadioLog`.

A robot that records its pose and a signal-strength reading on two topics can be read
straight from the bag::

    from gmfloc.radio.rosbag import read_bag
    from gmfloc.radio.logs import write_log

    log = read_bag("run.bag", pose_topic="/odom", signal_topic="/rssi")     # ROS 1
    log = read_bag("run_ros2/", pose_topic="/odom", signal_topic="/radio",  # ROS 2
                   signal_field="snr")
    write_log("run.csv", log)                                               # the CSV form

* **Pose**: ``nav_msgs/msg/Odometry`` (``pose.pose.position``),
  ``geometry_msgs/msg/PoseStamped`` (``pose.position``) or
  ``geometry_msgs/msg/PoseWithCovarianceStamped`` (``pose.pose.position``); ``x``, ``y``
  in m, in the frame the robot's SLAM/odometry publishes; with ``keep_z=True`` the
  position's ``z`` too (m: the receiver's height, e.g. a drone's, written as the log's
  ``z`` column — measured in the frame the model's ``source_height`` is given in).
* **Signal**: any message with a numeric field reached by the dotted ``signal_field``
  (``std_msgs/msg/Float32`` → ``data``; a custom message → e.g. ``snr`` or
  ``reading.rssi``). A NaN/inf value is kept as "no reading" (NaN) and counted.
* **Time**: a message's ``header.stamp`` when it has a header with a non-zero stamp, else
  the time the bag recorded it. The pose is interpolated linearly to each signal's time;
  signals before the first or after the last pose are dropped and counted in
  ``meta["dropped"]``. ``t`` is in seconds from the first pose (``meta["t0_ns"]``, the
  absolute time in ns).
* **Outlying pose stamps**: a pose stamped more than ``max(60 s, the signals' time
  span)`` (:data:`POSE_MARGIN_S`) before the first or after the last signal is dropped —
  one pose with a corrupt (e.g. far-future) stamp would otherwise stretch the track's
  clock and the interpolation — and counted in ``meta["dropped_poses"]`` (``gmfloc
  radio`` prints a warning line for them).
* **Corrupt bags**: every error the ``rosbags`` library raises while reading (a
  truncated or overwritten file can make it raise anything, an ``AssertionError`` or a
  ``MemoryError`` included) is a :class:`~gmfloc.radio.logs.LogFormatError` naming
  the file.

ROS 1 ``.bag`` files are read with :class:`rosbags.rosbag1.Reader` (type store
``ROS1_NOETIC``), ROS 2 bag directories and ``.mcap``/``.db3`` files with
:class:`rosbags.rosbag2.Reader` (``ROS2_HUMBLE``); message types not in the store are
registered from the definitions the bag carries. Needs the optional extra
``pip install 'gmfloc[ros]'``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.radio.logs import LogFormatError, RadioLog, read_meta

__all__ = ["POSE_MARGIN_S", "POSE_TYPES", "read_bag"]

#: supported pose message types → attribute path of their position
POSE_TYPES: dict[str, tuple[str, ...]] = {
    "nav_msgs/msg/Odometry": ("pose", "pose", "position"),
    "geometry_msgs/msg/PoseStamped": ("pose", "position"),
    "geometry_msgs/msg/PoseWithCovarianceStamped": ("pose", "pose", "position"),
}

_ROS2_SUFFIXES = (".mcap", ".db3")

#: the smallest margin (s) around the signals' time span within which poses are kept
POSE_MARGIN_S = 60.0


def _fields(msg: object) -> list[str]:
    names = getattr(msg, "__dataclass_fields__", {})
    return [n for n in names if not n.startswith("__")]


def _get(msg: object, path: tuple[str, ...]) -> object:
    for part in path:
        msg = getattr(msg, part)
    return msg


def _stamp_ns(msg: object, received_ns: int) -> int:
    """Header stamp (ns) of ``msg`` if it has a non-zero one, else ``received_ns``."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return received_ns
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns if ns != 0 else received_ns


def _describe(exc: BaseException) -> str:
    """An exception of the bag library in a few words (type and message, cut)."""
    text = " ".join(str(exc).split())
    text = text if len(text) <= 200 else text[:200] + "…"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _is_number(v: object) -> bool:
    numeric = isinstance(v, int | float | np.integer | np.floating)
    return numeric and not isinstance(v, bool | np.bool_)


def read_bag(
    path: str | os.PathLike,
    *,
    pose_topic: str,
    signal_topic: str,
    signal_field: str = "data",
    robot: str = "r1",
    truth: str | os.PathLike | Mapping[str, Any] | None = None,
    keep_z: bool = False,
) -> RadioLog:
    """Read one robot's pose and signal topics from a ROS 1 or ROS 2 bag.

    Returns a :class:`RadioLog` with one row per signal message inside the pose's time
    span: ``t`` (s from the first pose), ``robot`` (``robot``), ``xy`` the interpolated
    position (m), ``z`` the interpolated height (m) with ``keep_z`` (else ``None``),
    ``snr`` the field ``signal_field`` (NaN when not finite). ``meta`` holds
    ``truth`` (a dict like a side file, or the path of a JSON side file: ``sources``,
    ``assignment``), ``dropped`` (``{"before first pose": n, "after last pose": n,
    "non-finite": n}``), ``t0_ns``, ``bag``, ``pose_topic``, ``signal_topic`` and
    ``signal_field``.

    Raises :class:`LogFormatError` (naming the file) for a path that is not a readable
    bag, an unknown topic (the message lists the bag's topics and types), an unsupported
    pose type, a field path that is missing or not numeric, or no pose / signal messages;
    :class:`GmflocError` if ``rosbags`` is not installed.
    """
    try:
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.rosbag1 import Reader as Reader1
        from rosbags.rosbag1 import ReaderError as ReaderError1
        from rosbags.rosbag2 import Reader as Reader2
        from rosbags.rosbag2 import ReaderError as ReaderError2
        from rosbags.typesys import (
            Stores,
            TypesysError,
            get_types_from_idl,
            get_types_from_msg,
            get_typestore,
        )
    except ImportError:
        raise GmflocError(
            "read_bag: reading ROS bags needs the optional package rosbags: "
            "pip install 'gmfloc[ros]'"
        ) from None

    path = Path(path)
    if not path.exists():
        raise LogFormatError(f"{path}: bag not found")
    if path.is_file() and path.suffix == ".bag":
        reader_cls: type = Reader1
        typestore = get_typestore(Stores.ROS1_NOETIC)
        deserialize = typestore.deserialize_ros1
    elif path.is_dir() or path.suffix in _ROS2_SUFFIXES:
        reader_cls = Reader2
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        deserialize = typestore.deserialize_cdr
    else:
        raise LogFormatError(
            f"{path}: not a ROS bag (expected a ROS 1 .bag file, a ROS 2 bag directory or "
            f"a .mcap/.db3 file)"
        )
    if not signal_field or any(not p.isidentifier() for p in signal_field.split(".")):
        raise GmflocError(
            f"read_bag: signal_field must be a dotted field path, got {signal_field!r}"
        )
    field_path = tuple(signal_field.split("."))
    if pose_topic == signal_topic:
        raise GmflocError(f"read_bag: pose_topic and signal_topic are both {pose_topic!r}")
    if not isinstance(keep_z, bool):
        raise GmflocError(f"read_bag: keep_z must be True or False, got {keep_z!r}")
    if not (isinstance(robot, str) and robot.strip() and robot.isprintable()):
        raise GmflocError(f"read_bag: robot must be a non-empty printable id, got {robot!r}")

    meta: dict[str, Any] = {}
    if truth is not None:
        meta = dict(truth) if isinstance(truth, Mapping) else read_meta(Path(truth))

    # a corrupt bag makes rosbags raise about anything (ReaderError, OSError, KeyError,
    # AssertionError, OverflowError, MemoryError, sqlite3 errors, …): all of it is a bad bag
    read_errors = (ReaderError1, ReaderError2, Exception)
    try:
        reader = reader_cls(path)
        reader.open()
    except read_errors as exc:
        raise LogFormatError(f"{path}: cannot read the bag: {_describe(exc)}") from None
    try:
        topics = reader.topics

        def listing() -> str:
            return ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items())) or "none"

        for name, topic in (("pose_topic", pose_topic), ("signal_topic", signal_topic)):
            if topic not in topics:
                raise LogFormatError(
                    f"{path}: {name} {topic!r} is not in the bag; its topics: {listing()}"
                )
        pose_type = topics[pose_topic].msgtype
        if pose_type not in POSE_TYPES:
            raise LogFormatError(
                f"{path}: pose topic {pose_topic!r} has type {pose_type}; supported: "
                f"{', '.join(POSE_TYPES)}"
            )
        # message types the store does not know: register them from the bag's definitions
        for topic in (pose_topic, signal_topic):
            for conn in topics[topic].connections:
                if conn.msgtype in typestore.fielddefs:
                    continue
                fmt, text = conn.msgdef.format, conn.msgdef.data
                try:
                    if fmt == MessageDefinitionFormat.MSG:
                        typestore.register(get_types_from_msg(text, conn.msgtype))
                    elif fmt == MessageDefinitionFormat.IDL:
                        typs: dict[str, Any] = {}
                        sep = "=" * 80 + "\n"
                        for part in text.split(sep)[1:] if text.startswith(sep) else [text]:
                            body = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
                            typs.update(get_types_from_idl(body))
                        typestore.register(typs)
                except TypesysError as exc:
                    raise LogFormatError(
                        f"{path}: cannot parse the definition of {conn.msgtype}: {exc}"
                    ) from None
                if conn.msgtype not in typestore.fielddefs:
                    raise LogFormatError(
                        f"{path}: message type {conn.msgtype} on {topic!r} is unknown and the "
                        f"bag carries no definition of it"
                    )

        pose_conns = topics[pose_topic].connections
        sig_conns = topics[signal_topic].connections
        pose_t: list[int] = []
        pose_xy: list[tuple[float, float, float]] = []
        sig_t: list[int] = []
        sig_v: list[float] = []
        for conn, received, raw in reader.messages(connections=[*pose_conns, *sig_conns]):
            try:
                msg = deserialize(raw, conn.msgtype)
            except Exception as exc:  # rosbags raises assorted errors on corrupt data
                raise LogFormatError(
                    f"{path}: cannot deserialise a {conn.msgtype} message on {conn.topic!r}: "
                    f"{_describe(exc)}"
                ) from None
            if conn.topic == pose_topic:
                p = _get(msg, POSE_TYPES[pose_type])
                pose_t.append(_stamp_ns(msg, received))
                pose_xy.append((float(p.x), float(p.y), float(p.z)))  # type: ignore[attr-defined]
                continue
            try:
                value = _get(msg, field_path)
            except AttributeError:
                raise LogFormatError(
                    f"{path}: signal topic {signal_topic!r} ({conn.msgtype}) has no field "
                    f"{signal_field!r}; its fields: {', '.join(_fields(msg))}"
                ) from None
            if not _is_number(value):
                raise LogFormatError(
                    f"{path}: field {signal_field!r} of {conn.msgtype} on {signal_topic!r} is "
                    f"not a number (got {type(value).__name__})"
                )
            sig_t.append(_stamp_ns(msg, received))
            sig_v.append(float(value))  # type: ignore[arg-type]
    except read_errors as exc:
        if isinstance(exc, GmflocError):
            raise
        raise LogFormatError(f"{path}: cannot read the bag: {_describe(exc)}") from None
    finally:
        try:
            reader.close()
        except Exception:  # a corrupt bag may fail to close as well
            pass

    if not pose_t:
        raise LogFormatError(f"{path}: no pose messages on {pose_topic!r}")
    if not sig_t:
        raise LogFormatError(f"{path}: no signal messages on {signal_topic!r}")
    return _to_log(
        path, np.array(pose_t), np.array(pose_xy), np.array(sig_t), np.array(sig_v), robot,
        keep_z=keep_z,
        meta={
            **meta,
            "bag": str(path),
            "pose_topic": pose_topic,
            "signal_topic": signal_topic,
            "signal_field": signal_field,
        },
    )


def _to_log(
    path: Path,
    pose_t: NDArray,
    pose_xy: NDArray,
    sig_t: NDArray,
    sig_v: NDArray,
    robot: str,
    meta: dict[str, Any],
    keep_z: bool = False,
) -> RadioLog:
    """Interpolate the pose (ns, m; ``pose_xy`` (P, 2) or (P, 3)) to the signal times and
    build the log (with the ``z`` column for ``keep_z``)."""
    if keep_z and pose_xy.shape[1] < 3:
        raise LogFormatError(f"{path}: keep_z: the poses carry no z")
    if not keep_z:
        pose_xy = pose_xy[:, :2]
    order = np.argsort(pose_t, kind="stable")
    pose_t, pose_xy = pose_t[order], pose_xy[order]
    if not np.all(np.isfinite(pose_xy)):
        raise LogFormatError(f"{path}: a pose on {meta['pose_topic']!r} is not finite")
    order = np.argsort(sig_t, kind="stable")
    sig_t, sig_v = sig_t[order], sig_v[order]
    margin_ns = max(POSE_MARGIN_S * 1e9, float(sig_t[-1] - sig_t[0]))
    near = (pose_t >= sig_t[0] - margin_ns) & (pose_t <= sig_t[-1] + margin_ns)
    outliers = int((~near).sum())
    if outliers:
        if not near.any():
            raise LogFormatError(
                f"{path}: no pose on {meta['pose_topic']!r} is stamped within "
                f"{margin_ns / 1e9:g} s of the signals' time span"
            )
        pose_t, pose_xy = pose_t[near], pose_xy[near]
        meta = {**meta, "dropped_poses": {
            f"stamped more than {margin_ns / 1e9:g} s outside the signals' time span": outliers}}
    t0 = int(pose_t[0])
    before, after = sig_t < pose_t[0], sig_t > pose_t[-1]
    keep = ~before & ~after
    sig_t, sig_v = sig_t[keep], sig_v[keep]
    nonfinite = ~np.isfinite(sig_v)
    dropped = {
        "before first pose": int(before.sum()),
        "after last pose": int(after.sum()),
        "non-finite": int(nonfinite.sum()),
    }
    if sig_t.size == 0:
        raise LogFormatError(
            f"{path}: no signal message on {meta['signal_topic']!r} lies within the time span "
            f"of the poses ({dropped['before first pose']} before, "
            f"{dropped['after last pose']} after)"
        )
    tp = (pose_t - t0) / 1e9
    ts = (sig_t - t0) / 1e9
    xy = np.column_stack([np.interp(ts, tp, pose_xy[:, 0]), np.interp(ts, tp, pose_xy[:, 1])])
    snr = np.where(nonfinite, np.nan, sig_v)
    return RadioLog(
        t=ts,
        robot=np.full(ts.shape, robot),
        xy=xy,
        snr=snr,
        meta={**meta, "dropped": dropped, "t0_ns": t0},
        z=np.interp(ts, tp, pose_xy[:, 2]) if keep_z else None,
    )
