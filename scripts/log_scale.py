"""How much memory and time reading and calibrating a large radio log takes.

::

    python scripts/log_scale.py --rows 1000000            # 10^6 rows
    python scripts/log_scale.py --rows 10000000 --keep DIR

Writes a synthetic log of ``--rows`` rows (4 robots, each with its own source,
log-distance readings, about 10 % without a reading) with
:func:`gmfloc.radio.logs.write_log`, then runs each phase in a fresh Python
process and prints its wall time and memory:

- ``read``: :func:`gmfloc.radio.logs.read_log`;
- ``calibrate``: ``read_log`` then :func:`gmfloc.radio.calibrate.calibrate_log`.

Memory is the child's peak resident set (``VmHWM``, else ``ru_maxrss``; it
includes the interpreter, NumPy and gmfloc's imports, printed too) and, for ``calibrate``, the
``tracemalloc`` peak of the calibration itself (above the log already in
memory); ``--trace-read`` adds the ``tracemalloc`` peak of reading (which
slows it). Each phase runs in a fresh process, so the numbers do not depend
on what the parent holds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np


def make_log(path: Path, rows: int, seed: int = 0) -> float:
    """Write a ``rows``-row log at ``path``; return the seconds it took."""
    from gmfloc.radio.logs import RadioLog, write_log

    rng = np.random.default_rng(seed)
    robots = np.array(["r1", "r2", "r3", "r4"])
    k = np.arange(rows)
    robot = robots[k % len(robots)]
    t = (k // len(robots)).astype(float) * 0.5
    xy = rng.uniform(0.0, 60.0, size=(rows, 2)).round(3)
    sources = {f"s{i + 1}": [10.0 + 10 * i, 30.0] for i in range(len(robots))}
    src = np.array([sources[f"s{i + 1}"] for i in range(len(robots))])[k % len(robots)]
    d = np.maximum(np.linalg.norm(xy - src, axis=1), 0.5)
    los = rng.random(rows) < np.where(d < 15, 0.8, 0.2)
    snr = np.where(los, -20 * np.log10(d) + 60, -35 * np.log10(d) + 55)
    snr = np.round(snr + rng.normal(0, 3, rows))
    snr[rng.random(rows) < 0.1] = np.nan
    log = RadioLog(t=t, robot=robot, xy=xy, snr=snr, meta={
        "sources": sources, "assignment": {r: f"s{i + 1}" for i, r in enumerate(robots)},
    })
    t0 = time.perf_counter()
    write_log(path, log)
    return time.perf_counter() - t0


def _rss_mb() -> float:
    """Peak resident set of this process so far (MB): ``VmHWM`` where there is one (it
    starts afresh at ``exec``, unlike ``ru_maxrss``, which keeps the parent's peak)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1e3  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3  # KiB on Linux


def phase(name: str, path: str, trace_read: bool = False) -> dict:
    """Run one phase in this process; return its figures."""
    from gmfloc.radio.calibrate import calibrate_log
    from gmfloc.radio.logs import read_log

    out: dict = {"phase": name, "rss_before_mb": _rss_mb()}
    if trace_read:  # slows the Python parts of reading several-fold
        tracemalloc.start()
    t0 = time.perf_counter()
    log = read_log(path)
    out.update(rows=len(log), read_s=time.perf_counter() - t0, read_rss_mb=_rss_mb())
    if trace_read:
        out["read_tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    if name == "calibrate":
        tracemalloc.start()
        t0 = time.perf_counter()
        calibrate_log(log)
        out["calibrate_s"] = time.perf_counter() - t0
        out["calibrate_tracemalloc_peak_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        out["calibrate_rss_mb"] = _rss_mb()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=float, default=1e6, help="rows of the log (default 1e6)")
    ap.add_argument("--keep", metavar="DIR", help="write the log into DIR and keep it")
    ap.add_argument("--trace-read", action="store_true",
                    help="also the tracemalloc peak of reading (much slower)")
    ap.add_argument("--phase", choices=["write", "read", "calibrate"], help=argparse.SUPPRESS)
    ap.add_argument("--rows-of-log", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--log", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phase == "write":
        print(json.dumps({"write_s": make_log(Path(args.log), args.rows_of_log)}))
        return 0
    if args.phase:
        print(json.dumps(phase(args.phase, args.log, args.trace_read)))
        return 0
    rows = int(args.rows)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(args.keep or tmp)
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"scale_{rows}.csv"
        # in a child too: this process stays small (its peak is not the children's)
        res = subprocess.run([sys.executable, __file__, "--phase", "write", "--log", str(path),
                              "--rows-of-log", str(rows)], capture_output=True, text=True,
                             check=True)
        w = json.loads(res.stdout)["write_s"]
        print(f"{rows} rows: written {path} ({path.stat().st_size / 1e6:.0f} MB) in {w:.1f} s")
        for name in ("read", "calibrate"):
            cmd = [sys.executable, __file__, "--phase", name, "--log", str(path)]
            if args.trace_read and name == "read":
                cmd.append("--trace-read")
            res = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
            if res.returncode:
                print(f"{name}: failed ({res.returncode}): {res.stderr.strip()[-2000:]}")
                continue
            r = json.loads(res.stdout)
            line = f"{name}: read {r['read_s']:.1f} s, peak RSS {r['read_rss_mb']:.0f} MB"
            if "read_tracemalloc_peak_mb" in r:
                line += f" (tracemalloc peak {r['read_tracemalloc_peak_mb']:.0f} MB)"
            if name == "calibrate":
                line += (f"; calibrate {r['calibrate_s']:.1f} s, peak RSS "
                         f"{r['calibrate_rss_mb']:.0f} MB, tracemalloc peak "
                         f"{r['calibrate_tracemalloc_peak_mb']:.0f} MB above the log")
            print(line + f" (interpreter + NumPy: {r['rss_before_mb']:.0f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
