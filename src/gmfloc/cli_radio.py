"""``gmfloc radio simulate | localize | bench`` and ``gmfloc demo`` (SPEC §3).

::

    gmfloc radio simulate --scenario nlos --seed 1 --out run.csv
    gmfloc radio localize run.csv --filter gmf --particles 3000 --out DIR [--json]
    gmfloc radio bench --scenario both --runs 20 --particles 3000 \\
        --filters gmf,pgm-ds,pgm-du,pf --out DIR [--json]
    gmfloc demo [--out DIR]

Bad input (unknown scenario or filter, a malformed log, a robot with no
readings, an unwritable output) is one ``gmfloc: error: ...`` line and exit
status 2, with nothing written.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
import time
import zlib
from pathlib import Path
from typing import Any

from gmfloc.errors import GmflocError

__all__ = ["add_demo_arguments", "add_radio_arguments", "run_demo", "run_radio"]


def _cli():  # the shared helpers of gmfloc.cli (imported late: cli imports this module)
    from gmfloc import cli

    return cli


def _positive(name: str, value: int | None) -> None:
    if value is not None and value < 1:
        raise _cli().UsageError(f"--{name}: expected a positive integer, got {value}")


def _load_model(path: str | None):
    from gmfloc.models.radio import RadioSNR

    if path is None:
        return RadioSNR(), {}
    try:
        params = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise _cli().UsageError(f"--model: cannot read {path!r}: {exc}") from None
    except ValueError as exc:
        raise _cli().UsageError(f"--model: {path!r} is not valid JSON: {exc}") from None
    if isinstance(params, dict) and isinstance(params.get("model"), dict):
        params = params["model"]
    if not isinstance(params, dict):
        raise _cli().UsageError(f"--model: {path!r}: expected a JSON object of model parameters")
    try:
        model = RadioSNR(**params)
    except (GmflocError, TypeError) as exc:
        raise _cli().UsageError(f"--model: {path!r}: {exc}") from None
    if model.n != 2:
        raise _cli().UsageError(f"--model: {path!r}: dim must be 2 (logs are 2-D), got {model.n}")
    return model, params


# --- simulate --------------------------------------------------------------------
def _simulate(args: argparse.Namespace, argv: list[str]) -> int:
    import numpy as np

    from gmfloc.io import RadioLog, write_log
    from gmfloc.sim import load_scenario, simulate

    cli = _cli()
    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise cli.UsageError(f"--out: expected a .csv file name, got {args.out!r}")
    cli._check_out_dir(out.parent if str(out.parent) else Path("."))
    try:
        sc = load_scenario(args.scenario)
        sim = simulate(sc, np.random.default_rng(args.seed))
    except GmflocError as exc:
        raise cli.UsageError(str(exc)) from None
    log = sim.log
    meta = dict(log.meta)
    meta["seed"] = args.seed
    meta["prior"] = {"mean": sc.prior_mean().tolist(), "cov": sc.prior_cov().tolist()}
    meta["command"] = cli._command_line(argv)
    log = RadioLog(t=log.t, robot=log.robot, xy=log.xy, snr=log.snr, meta=meta)
    out.parent.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = write_log(out, log)
    ok = np.isfinite(log.snr)
    print(
        f"{sc.name}: {len(log)} rows, robots {','.join(log.robots())}, "
        f"{100 * ok.mean():.0f} % with a reading, LOS {100 * sim.los.mean():.0f} %; "
        f"written {csv_path} and {json_path}"
    )
    return 0


# --- localize --------------------------------------------------------------------
def _localize_options(items: list[str], filt: str) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    cli = _cli()
    for item in items:
        lhs = item.partition("=")[0]
        spec = item if "." in lhs else f"{filt}.{item}"
        for name, kv in cli.parse_filter_options([spec]).items():
            if name != filt:
                raise cli.UsageError(f"--option: {item!r} is for filter {name!r}, not {filt!r}")
            opts.update(kv)
    return opts


def _localize(args: argparse.Namespace, argv: list[str]) -> int:
    import numpy as np

    from gmfloc.benchmarks.radio import (
        localize_track,
        prior_for,
        summarize_localization,
        validate_setup,
    )
    from gmfloc.io import read_log

    cli = _cli()
    _positive("particles", args.particles)
    out = Path(args.out)
    cli._check_out_dir(out)
    model, _ = _load_model(args.model)
    options = _localize_options(args.option, args.filter)
    try:
        opts = validate_setup([args.filter], args.particles, {args.filter: options}, model)
        log = read_log(args.log, truth=args.truth)
        robots = log.robots() if not args.robot else list(dict.fromkeys(
            r.strip() for r in args.robot.split(",") if r.strip()))
        tracks = [log.track(r) for r in robots]
        for tr in tracks:
            if tr.n_readings == 0:
                raise GmflocError(f"{args.log}: robot {tr.robot!r} has no readings at all")
        priors = [prior_for(log, tr, args.prior_std) for tr in tracks]
    except GmflocError as exc:
        raise cli.UsageError(str(exc)) from None
    per: dict[str, Any] = {}
    buf = io.StringIO()
    rows = csv.writer(buf, lineterminator="\n")
    rows.writerow(["t", "robot", "x", "y", "snr", "est_x", "est_y", "cov_xx", "cov_xy", "cov_yy",
                   "n_components", "iteration_time_s", "error_m"])
    for tr, prior in zip(tracks, priors, strict=True):
        # each robot's seed depends on its id only, not on which other robots are selected
        rng = np.random.default_rng([args.seed, zlib.crc32(tr.robot.encode())])
        res = localize_track(tr, args.filter, args.particles, rng, prior, model,
                             opts[args.filter])
        per[tr.robot] = {"filter": args.filter, **summarize_localization(res)}
        err = res["error"]
        for k in range(len(tr)):
            c = res["cov"][k]
            rows.writerow([
                repr(float(tr.t[k])), tr.robot, repr(float(tr.xy[k, 0])), repr(float(tr.xy[k, 1])),
                "" if not np.isfinite(tr.snr[k]) else f"{tr.snr[k]:g}",
                f"{res['mean'][k, 0]:.6g}", f"{res['mean'][k, 1]:.6g}",
                f"{c[0, 0]:.6g}", f"{c[0, 1]:.6g}", f"{c[1, 1]:.6g}",
                str(int(res["n_components"][k])), f"{res['iter_s'][k]:.6g}",
                "" if err is None else f"{err[k]:.6g}",
            ])
    summary = per[tracks[0].robot] if len(tracks) == 1 else {"robots": per}
    try:
        out.mkdir(parents=True, exist_ok=True)
        cli._write_text(out / "estimates.csv", buf.getvalue())
        cli._write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    except OSError as exc:
        cli._err(f"cannot write results to {str(out)!r}: {exc}")
        return 1
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for r, s in per.items():
            e = "unknown" if s["mean_error_m"] is None else f"{s['mean_error_m']:.2f} m"
            fe = "unknown" if s["final_error_m"] is None else f"{s['final_error_m']:.2f} m"
            print(f"{r}: {args.filter} N={args.particles}, {s['steps']} steps, mean error {e}, "
                  f"final error {fe}, {1e3 * s['iteration_time_s']:.3f} ms/iteration, "
                  f"final estimate ({s['final_estimate'][0]:.2f}, {s['final_estimate'][1]:.2f})")
    return 0


# --- bench -----------------------------------------------------------------------
_SCENARIO_SETS = {"both": ["los", "nlos"]}


def _bench_like(args: argparse.Namespace, argv: list[str], scenarios: list[str],
                title: str) -> int:
    from gmfloc.benchmarks.radio import format_table, run_radio_bench, validate_setup
    from gmfloc.montecarlo import default_workers
    from gmfloc.sim import load_scenario

    cli = _cli()
    _positive("particles", args.particles)
    _positive("runs", args.runs)
    _positive("workers", args.workers)
    filters = [f.strip() for f in args.filters.split(",") if f.strip()]
    options = cli.parse_filter_options(args.option)
    out = Path(args.out)
    cli._check_out_dir(out)
    model, model_params = _load_model(getattr(args, "model", None))
    try:
        for s in scenarios:
            load_scenario(s)
        options = validate_setup(filters, args.particles, options, model)
    except GmflocError as exc:
        raise cli.UsageError(str(exc)) from None
    workers = args.workers if args.workers is not None else default_workers()
    try:
        report, captures = run_radio_bench(
            scenarios, filters, n_particles=args.particles, n_runs=args.runs, seed=args.seed,
            workers=workers, scheduler=args.scheduler, options=options,
            model_params=model_params, progress=not args.no_progress,
        )
    except GmflocError as exc:
        if "runs failed" in str(exc):
            cli._err(f"{exc}; nothing written")
            return 1
        raise cli.UsageError(str(exc)) from None
    command = cli._command_line(argv)
    report["config"]["command"] = command
    for f in report["failed_runs"]:
        print(f"{cli.PROG}: scenario {f['scenario']} run {f['run']} failed (seed {f['seed']}): "
              f"{f['error']}", file=sys.stderr)
    table = format_table(report)
    t0 = time.perf_counter()
    try:
        from gmfloc.benchmarks.radio_report import write_report

        write_report(out, report, captures, table, command, title=title)
    except OSError as exc:
        cli._err(f"cannot write results to {str(out)!r}: {exc}")
        return 1
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(table)
    if not args.no_progress:
        print(f"study {report['config']['study_wall_s']:.1f} s, figures "
              f"{time.perf_counter() - t0:.1f} s; written to {out}", file=sys.stderr)
    return 0


def _bench(args: argparse.Namespace, argv: list[str]) -> int:
    scenarios = _SCENARIO_SETS.get(args.scenario, [args.scenario])
    return _bench_like(args, argv, scenarios, "Radio source localisation benchmark")


def _common_study_arguments(p: argparse.ArgumentParser, runs: int, out: str | None) -> None:
    from gmfloc.benchmarks.radio import DEFAULT_FILTERS

    cli = _cli()
    p.add_argument("--filters", default=",".join(DEFAULT_FILTERS),
                   help="comma-separated filter names (default: %(default)s)")
    p.add_argument("--particles", type=int, default=3000, help="N (default: %(default)s)")
    p.add_argument("--runs", type=int, default=runs, help="Monte Carlo runs (default: %(default)s)")
    p.add_argument("--seed", type=cli._nonneg_int, default=1, help="master seed")
    p.add_argument("--workers", type=int, default=None, help="processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                   help="a filter option, e.g. gmf.branches=split (repeatable)")
    p.add_argument("--model", default=None, help="JSON file of RadioSNR parameters")
    if out is None:
        p.add_argument("--out", required=True, help="output directory")
    else:
        p.add_argument("--out", default=out, help="output directory (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the JSON report instead")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_radio_arguments(p: argparse.ArgumentParser) -> None:
    """The ``radio`` sub-commands."""
    cli = _cli()
    sub = p.add_subparsers(dest="radio_command", metavar="ACTION", parser_class=cli._Parser)
    s = sub.add_parser("simulate", help="simulate a scenario and write a log (CSV + JSON)")
    s.add_argument("--scenario", default="nlos", help="los, nlos or a scenario file")
    s.add_argument("--seed", type=cli._nonneg_int, default=1)
    s.add_argument("--out", required=True, help="the CSV log to write (side file: .json)")
    s.set_defaults(_radio=_simulate)
    loc = sub.add_parser("localize", help="localise each robot's source from a log")
    loc.add_argument("log", help="CSV log t,robot,x,y,snr")
    loc.add_argument("--truth", default=None, help="JSON truth file (default: the side file)")
    loc.add_argument("--filter", default="gmf", help="filter name (default: %(default)s)")
    loc.add_argument("--particles", type=int, default=3000)
    loc.add_argument("--seed", type=cli._nonneg_int, default=1)
    loc.add_argument("--robot", default=None, help="comma-separated robot ids (default: all)")
    loc.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                     help="a filter option, e.g. mi_bound=project (repeatable)")
    loc.add_argument("--model", default=None, help="JSON file of RadioSNR parameters")
    loc.add_argument("--prior-std", type=float, default=30.0,
                     help="prior std (m) around the first position when the log has no prior")
    loc.add_argument("--out", required=True, help="output directory")
    loc.add_argument("--json", action="store_true", help="print the JSON summary")
    loc.set_defaults(_radio=_localize)
    b = sub.add_parser("bench", help="the paper's Tables III/IV on simulated scenarios")
    b.add_argument("--scenario", default="both", help="los, nlos, both, or a scenario file")
    _common_study_arguments(b, runs=20, out=None)
    b.set_defaults(_radio=_bench)


def run_radio(args: argparse.Namespace, argv: list[str]) -> int:
    if getattr(args, "_radio", None) is None:
        raise _cli().UsageError("radio: expected an action: simulate, localize or bench")
    return args._radio(args, argv)


# --- demo ------------------------------------------------------------------------
def add_demo_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="nlos", help="scenario (default: %(default)s)")
    _common_study_arguments(p, runs=2, out="results/demo")


def run_demo(args: argparse.Namespace, argv: list[str]) -> int:
    """The README's main job: the ``nlos`` scenario, the four filters, all figures."""
    return _bench_like(args, argv, [args.scenario], "gmfloc demo")
