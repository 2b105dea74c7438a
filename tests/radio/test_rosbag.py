"""gmfloc.radio.rosbag: small ROS 1 and ROS 2 bags written with rosbags, read back."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

# rosbags is in the dev extra: a missing one is a broken set-up, not a reason to skip
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gmfloc.errors import GmflocError
from gmfloc.radio.logs import LogFormatError, read_log, write_log
from gmfloc.radio.rosbag import read_bag

T0 = 1_700_000_000  # s, the bag's clock
LAG = 7_000_000  # ns between a message's stamp and the time the bag received it
CUSTOM = "gmfloc_test/msg/Radio"
CUSTOM_DEF = "std_msgs/Header header\nfloat64 snr\nstring note\n"


def _velocity(t):
    """Linear trajectory: x = 1 + 2 t, y = -3 + 0.5 t (m, t in s from T0)."""
    return 1.0 + 2.0 * t, -3.0 + 0.5 * t


def _height(t):
    """The pose's z (m): a climb of 1.5 m/s from 10 m."""
    return 10.0 + 1.5 * t


def _ns(t: float) -> int:
    """Absolute time (ns) of ``t`` s after T0, exactly."""
    return T0 * 1_000_000_000 + round(t * 1e9)


def _stamp(ts, ns: int):
    Time = ts.types["builtin_interfaces/msg/Time"]
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ts, ns: int):
    Header = ts.types["std_msgs/msg/Header"]
    kw = {"stamp": _stamp(ts, ns), "frame_id": "map"}
    if "seq" in dict(ts.fielddefs["std_msgs/msg/Header"][1]):
        kw["seq"] = 0
    return Header(**kw)


def _pose_msg(ts, kind: str, t: float, stamp: bool = True):
    g = ts.types
    x, y = _velocity(t)
    pose = g["geometry_msgs/msg/Pose"](
        position=g["geometry_msgs/msg/Point"](x=x, y=y, z=_height(t)),
        orientation=g["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    header = _header(ts, _ns(t) if stamp else 0)
    if kind == "geometry_msgs/msg/PoseStamped":
        return g[kind](header=header, pose=pose)
    cov = np.zeros(36)
    twist = g["geometry_msgs/msg/Twist"](
        linear=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        angular=g["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
    )
    return g["nav_msgs/msg/Odometry"](
        header=header,
        child_frame_id="base_link",
        pose=g["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
        twist=g["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
    )


def write_bag(
    path: Path,
    *,
    ros: int,
    pose_kind: str = "nav_msgs/msg/Odometry",
    pose_times=(0.0, 1.0, 2.0, 3.0, 4.0),
    signal_times=(-0.5, 0.25, 1.5, 2.0, 3.75, 4.5, 5.0),
    signal_kind: str = "std_msgs/msg/Float32",
    storage: str = "sqlite3",
    extra_topic: bool = False,
    pose_stamped: bool = True,
    nan_at: float | None = None,
) -> Path:
    """A bag with ``/odom`` (pose, header-stamped) and ``/rssi`` (signal = -40 - 10 t).

    Message receive times are offset by +7 ms from the header stamps, so a pose read
    at the receive time would be off."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    if signal_kind == CUSTOM:
        ts.register(get_types_from_msg(CUSTOM_DEF, CUSTOM))
    ser = ts.serialize_ros1 if ros == 1 else ts.serialize_cdr
    if ros == 1:
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    msgs = []
    for t in pose_times:
        msgs.append((_ns(t), "pose", _pose_msg(ts, pose_kind, t, stamp=pose_stamped)))
    for t in signal_times:
        if signal_kind == CUSTOM:
            msg = ts.types[CUSTOM](header=_header(ts, _ns(t)), snr=-40.0 - 10 * t, note="x")
            msgs.append((_ns(t), "sig", msg))
        else:
            # Float32 has no header: its time is the receive time (no offset here)
            value = np.nan if t == nan_at else -40.0 - 10 * t
            msgs.append((_ns(t) - LAG, "sig", ts.types[signal_kind](data=value)))
    msgs.sort(key=lambda m: m[0])
    with writer:
        conns = {
            "pose": writer.add_connection("/odom", pose_kind, typestore=ts),
            "sig": writer.add_connection("/rssi", signal_kind, typestore=ts),
        }
        if extra_topic:
            writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for stamp, which, msg in msgs:
            msgtype = pose_kind if which == "pose" else signal_kind
            writer.write(conns[which], stamp + LAG, ser(msg, msgtype))
    return path


CASES = [
    pytest.param(1, "nav_msgs/msg/Odometry", "sqlite3", id="ros1-odometry"),
    pytest.param(1, "geometry_msgs/msg/PoseStamped", "sqlite3", id="ros1-posestamped"),
    pytest.param(2, "nav_msgs/msg/Odometry", "sqlite3", id="ros2-odometry-db3"),
    pytest.param(2, "geometry_msgs/msg/PoseStamped", "mcap", id="ros2-posestamped-mcap"),
]


def _bag_path(tmp_path: Path, ros: int) -> Path:
    return tmp_path / ("run.bag" if ros == 1 else "run_ros2")


@pytest.mark.parametrize(("ros", "pose_kind", "storage"), CASES)
def test_interpolated_positions_exact_for_a_linear_trajectory(tmp_path, ros, pose_kind, storage):
    bag = write_bag(_bag_path(tmp_path, ros), ros=ros, pose_kind=pose_kind, storage=storage)
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi", robot="r7")
    # signals at -0.5 (before), 4.5 and 5.0 (after the last pose at 4.0) are dropped;
    # a Float32 has no header, so its time is the receive time (stamp - 7 ms + 7 ms)
    t_sig = np.array([0.25, 1.5, 2.0, 3.75])
    assert log.meta["dropped"] == {"before first pose": 1, "after last pose": 2, "non-finite": 0}
    np.testing.assert_allclose(log.t, t_sig, atol=1e-6)
    x, y = _velocity(t_sig)
    np.testing.assert_allclose(log.xy, np.column_stack([x, y]), atol=1e-6)
    np.testing.assert_allclose(log.snr, -40.0 - 10 * t_sig, rtol=1e-6)  # float32
    assert set(log.robot) == {"r7"}
    assert log.meta["t0_ns"] == T0 * 1_000_000_000
    assert log.meta["pose_topic"] == "/odom" and log.meta["signal_field"] == "data"


@pytest.mark.parametrize("ros", [1, 2])
def test_keep_z_interpolates_the_height_and_writes_the_z_column(tmp_path, ros):
    bag = write_bag(_bag_path(tmp_path, ros), ros=ros)
    flat = read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    assert flat.z is None
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi", keep_z=True)
    np.testing.assert_allclose(log.z, _height(log.t), atol=1e-6)
    np.testing.assert_array_equal(log.xy, flat.xy)
    path, _ = write_log(tmp_path / "drone.csv", log)
    assert path.read_text().startswith("t,robot,x,y,z,snr\n")
    np.testing.assert_array_equal(read_log(path).z, log.z)
    with pytest.raises(GmflocError, match="keep_z"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi", keep_z="yes")


@pytest.mark.parametrize("ros", [1, 2])
def test_custom_message_with_header_stamp_and_named_field(tmp_path, ros):
    bag = write_bag(
        _bag_path(tmp_path, ros), ros=ros, signal_kind=CUSTOM,
        pose_kind="geometry_msgs/msg/PoseStamped", storage="mcap",
    )
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi", signal_field="snr")
    t_sig = np.array([0.25, 1.5, 2.0, 3.75])  # header stamps: exact
    np.testing.assert_allclose(log.t, t_sig, atol=1e-9)
    x, y = _velocity(t_sig)
    np.testing.assert_allclose(log.xy, np.column_stack([x, y]), atol=1e-9)
    np.testing.assert_allclose(log.snr, -40.0 - 10 * t_sig)


def test_zero_header_stamp_falls_back_to_the_receive_time(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, pose_stamped=False)
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    # poses now carry their receive time (+LAG): a signal at s sees the pose of s - LAG
    lag = LAG / 1e9
    t_sig = np.array([0.25, 1.5, 2.0, 3.75])
    np.testing.assert_allclose(log.t, t_sig - lag, atol=1e-6)
    x, y = _velocity(t_sig - lag)
    np.testing.assert_allclose(log.xy, np.column_stack([x, y]), atol=1e-6)
    assert log.meta["dropped"] == {"before first pose": 1, "after last pose": 2, "non-finite": 0}


def test_non_finite_signal_is_no_reading(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, nan_at=1.5)
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    assert log.meta["dropped"]["non-finite"] == 1
    assert np.isnan(log.snr).tolist() == [False, True, False, False]


def test_round_trip_through_write_log_and_read_log(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1)
    truth = {"sources": {"s1": [5.0, 6.0]}, "assignment": {"r1": "s1"}}
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi", truth=truth)
    csv_path, _ = write_log(tmp_path / "run.csv", log)
    back = read_log(csv_path)
    np.testing.assert_allclose(back.t, log.t)
    np.testing.assert_allclose(back.xy, log.xy)
    np.testing.assert_allclose(back.snr, log.snr)
    assert back.robots() == ["r1"]
    assert back.meta["dropped"] == log.meta["dropped"]
    np.testing.assert_allclose(back.source_of("r1"), [5.0, 6.0])


def test_truth_from_a_json_side_file(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1)
    side = tmp_path / "truth.json"
    side.write_text('{"sources": {"s1": [1, 2]}}')
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi", truth=side)
    np.testing.assert_allclose(log.source_of("r1"), [1.0, 2.0])


@pytest.mark.parametrize("ros", [1, 2])
def test_unknown_topic_lists_the_bag_topics(tmp_path, ros):
    bag = write_bag(_bag_path(tmp_path, ros), ros=ros)
    with pytest.raises(LogFormatError, match=r"'/radio' is not in the bag") as err:
        read_bag(bag, pose_topic="/odom", signal_topic="/radio")
    msg = str(err.value)
    assert str(bag) in msg and "/odom (nav_msgs/msg/Odometry)" in msg
    assert "/rssi (std_msgs/msg/Float32)" in msg


@pytest.mark.parametrize("ros", [1, 2])
def test_no_pose_messages(tmp_path, ros):
    bag = write_bag(_bag_path(tmp_path, ros), ros=ros, pose_times=())
    with pytest.raises(LogFormatError, match="no pose messages") as err:
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    assert str(bag) in str(err.value)


def test_no_signal_messages(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, signal_times=())
    with pytest.raises(LogFormatError, match="no signal messages") as err:
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    assert str(bag) in str(err.value)


def test_all_signals_outside_the_pose_span(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, signal_times=(-1.0, 9.0))
    with pytest.raises(LogFormatError, match=r"1 before, 1 after"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi")


@pytest.mark.parametrize("ros", [1, 2])
def test_bad_field_path(tmp_path, ros):
    bag = write_bag(_bag_path(tmp_path, ros), ros=ros)
    with pytest.raises(LogFormatError, match=r"no field 'snr'.*fields: data") as err:
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi", signal_field="snr")
    assert str(bag) in str(err.value)


def test_non_numeric_field(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, signal_kind=CUSTOM)
    with pytest.raises(LogFormatError, match=r"'note' .* is not a number \(got str\)"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi", signal_field="note")
    with pytest.raises(LogFormatError, match=r"'header' .* is not a number"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi", signal_field="header")


def test_unsupported_pose_type(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1)
    with pytest.raises(LogFormatError, match=r"has type std_msgs/msg/Float32; supported"):
        read_bag(bag, pose_topic="/rssi", signal_topic="/odom", signal_field="header.seq")


def test_not_a_bag(tmp_path):
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"this is not a rosbag\n")
    with pytest.raises(LogFormatError, match="cannot read the bag") as err:
        read_bag(junk, pose_topic="/odom", signal_topic="/rssi")
    assert str(junk) in str(err.value)
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    with pytest.raises(LogFormatError, match="not a ROS bag"):
        read_bag(other, pose_topic="/odom", signal_topic="/rssi")
    with pytest.raises(LogFormatError, match="bag not found"):
        read_bag(tmp_path / "missing.bag", pose_topic="/odom", signal_topic="/rssi")
    empty_dir = tmp_path / "empty_ros2"
    empty_dir.mkdir()
    with pytest.raises(LogFormatError, match="cannot read the bag"):
        read_bag(empty_dir, pose_topic="/odom", signal_topic="/rssi")


def test_argument_errors(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1)
    with pytest.raises(GmflocError, match="signal_field"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi", signal_field="a..b")
    with pytest.raises(GmflocError, match="both"):
        read_bag(bag, pose_topic="/odom", signal_topic="/odom")


def test_missing_rosbags_names_the_extra(tmp_path, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name.startswith("rosbags"):
            raise ImportError("no rosbags")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(GmflocError, match=r"pip install 'gmfloc\[ros\]'"):
        read_bag(tmp_path / "x.bag", pose_topic="/odom", signal_topic="/rssi")


def test_cli_localize_reads_a_bag_and_names_bad_topics(tmp_path):
    from support import run_cli

    bag = write_bag(_bag_path(tmp_path, 2), ros=2)
    rc, out, err = run_cli(["radio", "localize", str(bag), "--pose-topic", "/odom",
                            "--signal-topic", "/rssi", "--particles", "100", "--prior-std",
                            "5", "--out", str(tmp_path / "loc"), "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["steps"] == 4 and doc["readings"] == 4 and doc["mean_error_m"] is None
    rc, out, err = run_cli(["radio", "localize", str(bag), "--pose-topic", "/nope",
                            "--signal-topic", "/rssi", "--out", str(tmp_path / "x")])
    assert rc == 2 and "/nope" in err and "/odom" in err  # names the topic and lists others
    rc, out, err = run_cli(["radio", "localize", str(bag), "--out", str(tmp_path / "y")])
    assert rc == 2 and "--pose-topic" in err


# --- corrupt bags: every failure is a LogFormatError naming the file ---------------------
FUZZ_KINDS = [(1, "sqlite3"), (2, "sqlite3"), (2, "mcap")]


@pytest.fixture(scope="module")
def reference_bags(tmp_path_factory):
    """One good bag of each kind (ROS 1, ROS 2 sqlite3, ROS 2 mcap)."""
    d = tmp_path_factory.mktemp("fuzz-ref")
    return {(ros, storage): write_bag(d / f"ref{ros}{storage}{'.bag' if ros == 1 else ''}",
                                      ros=ros, storage=storage)
            for ros, storage in FUZZ_KINDS}


def _corrupt_copy(ref: Path, dest: Path, rng) -> Path:
    """A copy of bag ``ref`` at ``dest`` with a few random bytes overwritten (sometimes
    truncated as well)."""
    import shutil

    if ref.is_file():
        dest = dest.with_suffix(".bag")
        shutil.copy(ref, dest)
        target = dest
    else:
        shutil.copytree(ref, dest)
        target = next(f for f in sorted(dest.iterdir()) if f.suffix in (".db3", ".mcap"))
    data = bytearray(target.read_bytes())
    for _ in range(int(rng.choice([1, 2, 4, 8, 32]))):
        data[int(rng.integers(len(data)))] = int(rng.integers(256))
    if rng.random() < 0.1:
        data = data[: int(rng.integers(len(data)))]
    target.write_bytes(bytes(data))
    return dest


def _fuzz(reference_bags, tmp_path, n_per_kind, seed):
    rng = np.random.default_rng(seed)
    outcomes = {"read": 0, "refused": 0}
    for (ros, storage), ref in reference_bags.items():
        for i in range(n_per_kind):
            bag = _corrupt_copy(ref, tmp_path / f"b{ros}{storage}{i}", rng)
            try:
                log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
            except LogFormatError as exc:
                assert str(bag) in str(exc)
                outcomes["refused"] += 1
            else:  # a corruption the bag survives: still a usable log
                assert len(log) > 0 and log.xy.shape == (len(log), 2)
                outcomes["read"] += 1
    assert sum(outcomes.values()) == n_per_kind * len(reference_bags)
    return outcomes


def test_corrupt_bags_are_log_format_errors(reference_bags, tmp_path):
    """12 corrupt bags of each kind (36 in all); anything else escaping fails the test."""
    _fuzz(reference_bags, tmp_path, 12, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_many_corrupt_bags_are_log_format_errors(reference_bags, tmp_path, seed):
    """150 corrupt bags of each kind per seed (1350 in all)."""
    _fuzz(reference_bags, tmp_path, 150, seed=seed)


def _bag_with_a_far_future_pose(tmp_path: Path) -> Path:
    """Poses at 0…4 s and one more stamped 12 years later; signals at 0.5, 1.5, 3.5 s."""
    from rosbags.rosbag1 import Writer

    ts = get_typestore(Stores.ROS1_NOETIC)
    bag = tmp_path / "run.bag"
    far = 2_100_000_000  # s: the year 2036, 12 years after the others
    with Writer(bag) as w:
        pose = w.add_connection("/odom", "geometry_msgs/msg/PoseStamped", typestore=ts)
        sig = w.add_connection("/rssi", "std_msgs/msg/Float32", typestore=ts)
        for t in (0.0, 1.0, 2.0, 3.0, 4.0):
            w.write(pose, _ns(t), ts.serialize_ros1(
                _pose_msg(ts, "geometry_msgs/msg/PoseStamped", t), "geometry_msgs/msg/PoseStamped"))
        bad = _pose_msg(ts, "geometry_msgs/msg/PoseStamped", 0.0)
        bad.header.stamp.sec = far
        w.write(pose, _ns(4.5), ts.serialize_ros1(bad, "geometry_msgs/msg/PoseStamped"))
        for t in (0.5, 1.5, 3.5):
            w.write(sig, _ns(t), ts.serialize_ros1(ts.types["std_msgs/msg/Float32"](
                data=-40.0 - 10 * t), "std_msgs/msg/Float32"))
    return bag


def test_a_pose_with_a_far_future_stamp_is_dropped(tmp_path):
    bag = _bag_with_a_far_future_pose(tmp_path)
    log = read_bag(bag, pose_topic="/odom", signal_topic="/rssi")
    (why, n), = log.meta["dropped_poses"].items()
    assert n == 1 and "outside the signals' time span" in why
    x, y = _velocity(np.array([0.5, 1.5, 3.5]))
    np.testing.assert_allclose(log.xy, np.column_stack([x, y]), atol=1e-6)  # undistorted
    assert log.meta["dropped"]["after last pose"] == 0


def test_the_cli_warns_of_dropped_poses(tmp_path):
    from support import run_cli

    bag = _bag_with_a_far_future_pose(tmp_path)
    rc, out, err = run_cli(["radio", "localize", str(bag), "--pose-topic", "/odom",
                            "--signal-topic", "/rssi", "--particles", "50", "--prior-std", "5",
                            "--out", str(tmp_path / "loc"), "--json"])
    assert rc == 0, err
    assert f"gmfloc: {bag}: warning: dropped 1 pose(s) stamped more than 60 s outside the " \
           "signals' time span" in err
    assert json.loads(out)["steps"] == 3


def test_a_bag_whose_poses_are_all_far_from_the_signals_is_refused(tmp_path):
    bag = write_bag(tmp_path / "run.bag", ros=1, pose_times=(1000.0, 1001.0),
                    signal_times=(0.0, 1.0))
    with pytest.raises(LogFormatError, match="no pose on '/odom' is stamped within 60 s"):
        read_bag(bag, pose_topic="/odom", signal_topic="/rssi")

