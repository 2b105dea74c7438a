"""``gmfloc radio simulate | localize | calibrate | evaluate | bench | track``, ``gmfloc demo``.

::

    gmfloc radio simulate --scenario nlos --seed 1 --out run.csv
    gmfloc radio localize run.csv --filter gmf --particles 3000 --out DIR [--json] \\
        [--model FILE] [--estimate-offset | --estimate-slope] [--option KEY=VALUE] \\
        [--area XMIN,YMIN,XMAX,YMAX] [--source-height M] [--no-recovery] [--no-tempering] \\
        [--fuse]                                 # one joint filter per source, every robot
    gmfloc radio calibrate run.csv [--truth TRUTH.json] --out model.json
    gmfloc radio evaluate danis-ble-tracks [--protocol loo|generic] [--estimate-offset] \\
        [--out DIR] [--json]                                              # real data
    gmfloc radio bench --scenario both --runs 20 --particles 3000 \\
        --filters gmf,pgm-ds,pgm-du,pf --out DIR [--json] \\
        [--fusion independent|joint|decentralised --link-drop P --link-delay S] [--bound]
    gmfloc radio track --filter gmf [--model FILE] [--area ...] < lines.jsonl  # online
    gmfloc radio track --map FILE --policy info < lines.jsonl      # + "next_waypoint"
    gmfloc radio search --scenario both --policy info,greedy,explore --robots 2 \\
        --runs 20 --particles 3000 --out DIR [--json]               # autonomous search
    gmfloc demo [--out DIR]

``bench`` and ``demo`` (:mod:`gmfloc.cli.radio_study`) checkpoint every finished run
under ``DIR/.runs/``; ``--resume DIR`` continues an interrupted study (see
:mod:`gmfloc.studies.checkpoints`).

Bad input (unknown scenario or filter, a malformed log, a robot with no
readings, an unwritable output) is one ``gmfloc: error: ...`` line and exit
status 2, with nothing written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from gmfloc.cli.common import (
    PROG,
    Parser,
    UsageError,
    check_out_dir,
    command_line,
    filter_options_from_cli,
    nonneg_int,
    print_error,
    require_positive,
    split_names,
    write_text,
)
from gmfloc.cli.radio_fusion import (
    decide_tracking,
    error_texts,
    localize_fused,
    track_loop,
    write_localization,
)
from gmfloc.cli.radio_inputs import (
    GENERIC,
    MODEL_HELP,
    add_area_arguments,
    add_log_arguments,
    add_offset_arguments,
    add_study_arguments,
    first_readings_of,
    generic_flags,
    load_model,
    localize_config,
    offset_std,
    parse_area,
    prior_mean,
    read_radio_log,
    robot_list,
    scale_warnings,
    with_slope,
)
from gmfloc.cli.radio_mcap import (
    TrackRecorder,
    add_mcap_argument,
    belief_steps,
    open_recorder,
    record_localization,
)
from gmfloc.cli.radio_search import add_search_action, search_map
from gmfloc.cli.radio_stress import add_stress_action
from gmfloc.cli.radio_study import run_bench_action
from gmfloc.errors import GmflocError

__all__ = ["add_radio_arguments", "run_radio"]


# --- simulate --------------------------------------------------------------------
def _simulate(args: argparse.Namespace, argv: list[str]) -> int:
    import numpy as np

    from gmfloc.radio.logs import RadioLog, write_log
    from gmfloc.radio.sim import load_scenario, simulate

    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise UsageError(f"--out: expected a .csv file name, got {args.out!r}")
    check_out_dir(out.parent if str(out.parent) else Path("."))
    try:
        sc = load_scenario(args.scenario)
        sim = simulate(sc, np.random.default_rng(args.seed), every_source=args.every_source)
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    log = sim.log
    meta = dict(log.meta)
    meta["seed"] = args.seed
    meta["prior"] = {"mean": sc.prior_mean().tolist(), "cov": sc.prior_cov().tolist()}
    meta["command"] = command_line(argv)
    log = RadioLog(t=log.t, robot=log.robot, xy=log.xy, snr=log.snr, meta=meta, z=log.z,
                   source=log.source)
    if not out.parent.is_dir():  # a typo in the folder is not silently made a new one
        raise UsageError(f"--out: the folder {str(out.parent)!r} does not exist")
    try:
        # the pair is written in full before either file is replaced: a full disk, or an
        # --out that is not a regular file, leaves whatever was there as it was
        csv_path, json_path = write_log(out, log)
    except (OSError, GmflocError) as exc:  # UnsafeTargetError is both
        raise UsageError(f"cannot write the log {str(out)!r} and its side file: "
                         f"{exc}") from None
    ok = np.isfinite(log.snr)
    print(
        f"{sc.name}: {len(log)} rows, robots {','.join(log.robots())}, "
        f"{100 * ok.mean():.0f} % with a reading, LOS {100 * sim.los.mean():.0f} %; "
        f"written {csv_path} and {json_path}"
    )
    return 0


# --- localize --------------------------------------------------------------------
def _localize(args: argparse.Namespace, argv: list[str]) -> int:

    from gmfloc.filters import is_deterministic
    from gmfloc.models.offset import WithOffset
    from gmfloc.radio.calibrate import unknown_radio_prior
    from gmfloc.radio.localize import (
        area_for,
        check_prior_std,
        check_track,
        localize_track,
        prior_for,
        summarize_localization,
        track_rng,
        validate_setup,
    )

    require_positive("particles", args.particles)
    out = Path(args.out)
    check_out_dir(out)
    if args.fuse and getattr(args, "mcap", None) is not None:
        raise UsageError("--mcap: not with --fuse yet (one robot's run per file)")
    recorder = open_recorder(args)
    generic_flags(args)
    radio, _ = load_model(args.model, args.source_height)
    area = parse_area(args.area)
    model = with_slope(radio, args) if args.estimate_slope else radio
    options = filter_options_from_cli(args.option, default_filter=args.filter)
    robots = robot_list(args.robot)
    try:
        opts = validate_setup([args.filter], args.particles, options, model)
        check_prior_std(args.prior_std)
        log = read_radio_log(args)
        tracks = [log.track(r) for r in (robots or log.robots())]
        areas = [area_for(log, tr, area) for tr in tracks]
    except GmflocError as exc:
        raise UsageError(str(exc)) from None

    def wrap(model: Any, priors: list, groups: list) -> tuple[Any, list]:
        """The model and priors with the slope and / or the offset in the state
        (``--model generic``: the offset centred on the first readings of each prior's
        tracks, ``groups``)."""
        if args.model == GENERIC:
            model, std = WithOffset(model), offset_std(args)
            return model, [unknown_radio_prior(model, m, P, first_readings_of(*g), std)
                           for (m, P), g in zip(priors, groups, strict=True)]
        if args.estimate_slope:
            priors = [model.prior(m, P) for m, P in priors]
        if args.estimate_offset:  # state (x, y, [a,] b): the source's SNR offset b (dB)
            model = WithOffset(model)
            std = offset_std(args)
            priors = [model.prior(m, P, 0.0, std) for m, P in priors]
        return model, priors

    if args.fuse:
        return localize_fused(args, log, model, opts[args.filter], area, robots, wrap,
                              scale_warnings(args, radio, tracks, areas))
    try:
        for tr in tracks:
            if tr.n_readings == 0:
                raise GmflocError(f"{args.log}: robot {tr.robot!r} has no readings at all")
            check_track(tr)
        priors = [prior_for(log, tr, args.prior_std) for tr in tracks]
        warnings = scale_warnings(args, radio, tracks, areas)
        model, priors = wrap(model, priors, [[tr] for tr in tracks])
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    per: dict[str, Any] = {}
    results = []
    for tr, prior, box in zip(tracks, priors, areas, strict=True):
        # each robot's seed depends on its id only, not on which other robots are selected
        rng = track_rng(args.seed, tr.robot)
        try:
            res = localize_track(tr, args.filter, args.particles, rng, prior, model,
                                 opts[args.filter], area=box, recovery=not args.no_recovery,
                                 tempering=not args.no_tempering,
                                 capture_steps=belief_steps(recorder, len(tr)))
        except GmflocError as exc:  # nothing is written: bad input after all
            raise UsageError(f"{args.log}: robot {tr.robot!r}: {exc}") from None
        per[tr.robot] = {"filter": args.filter, **summarize_localization(res)}
        if res["offset"] is not None:
            per[tr.robot]["final_offset_db"] = float(res["offset"][-1])
        results.append(res)
    summary = per[tracks[0].robot] if len(tracks) == 1 else {"robots": per}
    summary["warnings"] = warnings
    summary["config"] = localize_config(args, argv, opts[args.filter])
    if not write_localization(out, zip(tracks, results, strict=True), summary):
        return 2
    if recorder is not None:
        try:
            record_localization(recorder, tracks, results)
        except OSError as exc:
            print_error(f"cannot write {args.mcap!r}: {exc}")
            return 2
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for r, s in per.items():
            e, fe = error_texts(s)
            size = "" if is_deterministic(args.filter) else f" N={args.particles}"
            print(f"{r}: {args.filter}{size}, {s['steps']} steps, mean error {e}, "
                  f"final error {fe}, {1e3 * s['iteration_time_s']:.3f} ms/iteration, "
                  f"final estimate ({s['final_estimate'][0]:.2f}, {s['final_estimate'][1]:.2f}), "
                  f"{s['recoveries']} recoveries")
    return 0


# --- calibrate -------------------------------------------------------------------
def _calibrate(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.radio.calibrate import calibrate_log
    from gmfloc.radio.localize import check_track

    out = Path(args.out)
    check_out_dir(out.parent if str(out.parent) else Path("."))
    robots = robot_list(args.robot)
    try:
        log = read_radio_log(args)
        for r in robots or []:
            if log.track(r).n_readings == 0:  # an unknown robot is an error, not an empty fit
                raise GmflocError(f"robot {r!r} has no readings at all")
        used = robots or log.robots()
        if sum(log.track(r).n_readings for r in used) == 0:
            raise GmflocError("no readings at all (every snr is empty): nothing to calibrate on")
        for r in used:
            if log.track(r).n_readings:  # positions and readings in range
                check_track(log.track(r))
        doc = calibrate_log(log, robots, per_source_offset=args.per_source_offset)
    except GmflocError as exc:
        raise UsageError(f"{args.log}: {exc}") from None
    doc["calibration"]["log"] = str(args.log)
    doc["calibration"]["command"] = command_line(argv)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_text(out, json.dumps(doc, indent=2) + "\n")
    except OSError as exc:
        print_error(f"cannot write {str(out)!r}: {exc}")
        return 2
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    m, c = doc["model"], doc["calibration"]
    print(f"{args.log}: {c['n_readings']} readings of {c['n_sources']} source(s), "
          f"{c['distance_range_m'][0]:.1f}–{c['distance_range_m'][1]:.1f} m; {c['method']}")
    print(f"  LOS  z = {m['p1_los']:.2f} log10 d + {m['p2_los']:.2f}  "
          f"(σ {c['sigma_los_db']:.1f} dB, {100 * c['los_fraction']:.0f} % of readings)")
    print(f"  NLOS z = {m['p1_nlos']:.2f} log10 d + {m['p2_nlos']:.2f}  "
          f"(σ {c['sigma_nlos_db']:.1f} dB)")
    print(f"  d_th {m['d_th']:.1f} m, R {m['R_min']:.1f}…{m['R_max']:.1f} dB² for readings "
          f"{m['z_hi']:.1f}…{m['z_lo']:.1f} dB"
          + (f", offset spread {c['offset_std_db']:.1f} dB" if "offset_std_db" in c else ""))
    print(f"written {out} (use it with --model {out})")
    return 0


# --- evaluate --------------------------------------------------------------------
def _evaluate(args: argparse.Namespace, argv: list[str]) -> int:
    from gmfloc.radio.datasets import load_dataset
    from gmfloc.radio.logs import read_log
    from gmfloc.studies.montecarlo import default_workers
    from gmfloc.studies.real import evaluate_dataset, format_table

    require_positive("particles", args.particles)
    out = None if args.out is None else Path(args.out)
    if out is not None:
        check_out_dir(out)
    filters = split_names(args.filters)
    sources = robot_list(args.sources, "--sources", "source ids")
    runs = robot_list(args.runs, "--runs", "run names")
    options = filter_options_from_cli(args.option)
    area = parse_area(args.area)
    progress = not (args.json or args.no_progress)  # a tqdm bar over the sources
    require_positive("workers", args.workers)
    try:
        if args.dataset.lower().endswith(".csv"):  # a log of one's own, with its truth
            from types import SimpleNamespace

            log = read_log(args.dataset, truth=args.truth, sentinels=args.sentinel)
            if not (log.meta.get("sources") and log.meta.get("assignment")):
                raise GmflocError(f"{args.dataset}: evaluating needs the truth: a side file "
                                  "or --truth with 'sources' and 'assignment'")
            ds = SimpleNamespace(name=Path(args.dataset).stem, log=log,
                                 dropped=log.meta.get("dropped", {}), citation="", licence="")
        else:
            ds = load_dataset(args.dataset, root=args.data_root)
        report = evaluate_dataset(
            ds, filters, args.particles, seed=args.seed, protocol=args.protocol,
            estimate_offset=args.estimate_offset, options=options, sources=sources, runs=runs,
            keep_tracks=out is not None and not args.no_figures, progress=progress,
            workers=args.workers if args.workers is not None else default_workers(),
            scheduler=args.scheduler,
            **({} if area is None else {"area": area}),
            **({} if args.source_height is None else {"source_height": args.source_height}))
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    tracks = report.pop("tracks", None)
    report["command"] = command_line(argv)
    text = json.dumps(report, indent=2) + "\n"
    if out is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            write_text(out / "results.json", text)
            write_text(out / "table.md", format_table(report) + "\n")
            if tracks is not None:
                from gmfloc.studies.real_plots import plot_dataset

                plot_dataset({**report, "tracks": tracks}, ds, out)
        except OSError as exc:
            print_error(f"cannot write results to {str(out)!r}: {exc}")
            return 2
    if args.json:
        print(text, end="")
        return 0
    print(f"{ds.name}: protocol {args.protocol}"
          f"{' + estimated offset' if args.estimate_offset else ''}, N={args.particles}, "
          f"{len(report['sources'])} sources, {report['elapsed_s']:.1f} s"
          + (f"; dropped readings: {report['dropped']}" if report["dropped"] else ""))
    print("time-averaged position error (m); batch-ls is an oracle-ish batch fit, not a filter")
    print(format_table(report))
    if out is not None:
        figs = "" if tracks is None else ", map.png, error_vs_time.png, errors.png"
        print(f"written {out}/results.json, table.md{figs}")
    return 0


# --- track -----------------------------------------------------------------------
def _track(args: argparse.Namespace, argv: list[str]) -> int:
    """Online tracking: JSON lines in (stdin), one JSON line out per accepted input.

    A refused line (malformed, non-finite, out of range, time going backwards or
    jumping forward by more than ``--max-gap``, longer than 1 MiB) is one
    ``gmfloc: line N: <problem>`` line on stderr (cut to 300 characters) and is
    skipped. EOF or SIGINT ends it with a ``{"summary": {...}}`` line and exit 0; a
    filter that fails on an accepted input ends it with an error line, the summary
    and exit 1. Bad settings (``--prior-std``, ``--prior-mean``, ``--model``, …) are
    refused before any input is read. A stdout that cannot be written (closed, full)
    ends it with one error line and exit 2 (:func:`gmfloc.cli.main.main`).
    """
    import numpy as np

    from gmfloc.radio.localize import position_prior
    from gmfloc.radio.multi_tracking import MultiTracker
    from gmfloc.radio.tracking import Tracker, read_line

    require_positive("particles", args.particles)
    generic_flags(args)
    model, _ = load_model(args.model, args.source_height)
    area = parse_area(args.area)
    options = filter_options_from_cli(args.option, default_filter=args.filter)[args.filter]
    mean = prior_mean(args.prior_mean)
    max_gap = None if args.max_gap == float("inf") else args.max_gap
    try:
        prior = None if mean is None else position_prior(mean, args.prior_std)
        offset = {"estimate_offset": True, "offset_std": offset_std(args)} \
            if args.estimate_offset else {}
        tracker = Tracker(args.filter, args.particles,
                          model=GENERIC if args.model == GENERIC else model,
                          rng=np.random.default_rng(args.seed), prior=prior,
                          prior_std=args.prior_std, max_gap_s=max_gap, area=area,
                          recovery=not args.no_recovery, tempering=not args.no_tempering,
                          estimate_slope=args.estimate_slope, **offset, **options)
        waypoints = None if args.map is None else search_map(args.map, args.policy)
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    recorder = open_recorder(args)
    mcap = None if recorder is None else TrackRecorder(recorder, tracker)
    binary = getattr(sys.stdin, "buffer", None)  # bytes: a line that is not UTF-8 is just bad
    read = binary.readline if binary is not None else sys.stdin.readline
    out = sys.stdout

    def refused(lineno: int, exc: Exception) -> None:
        text = " ".join(str(exc).split())
        text = text if len(text) <= 300 else text[:300] + "…"
        print(f"{PROG}: line {lineno}: {text}", file=sys.stderr, flush=True)

    held, several, stopped = decide_tracking(read)  # one robot's tracking or several's
    count = [0]

    def next_line() -> tuple[int, str | None, int]:
        if stopped and not held:  # track_loop's end "interrupted"
            raise KeyboardInterrupt
        got = held.pop(0) if held else read_line(read)
        count[0] += bool(got[1])
        return count[0], *got

    if several:
        for given, flag in ((waypoints, "--map"), (mcap, "--mcap")):
            if given is not None:
                raise UsageError(f"{flag}: not with inputs that name a robot or a source "
                                 "(several robots' tracking) yet")
        if args.estimate_offset or args.estimate_slope:
            raise UsageError("--estimate-offset / --estimate-slope: not with inputs that name "
                             "a robot or a source (several robots' tracking)")
        try:
            multi = MultiTracker(args.filter, args.particles, model=model, seed=args.seed,
                                 prior=prior, prior_std=args.prior_std, area=area,
                                 recovery=not args.no_recovery,
                                 tempering=not args.no_tempering, latency_s=args.latency,
                                 **options)
        except GmflocError as exc:
            raise UsageError(str(exc)) from None
    else:
        multi = None
    chosen = tracker if multi is None else multi

    def fail(lineno: int, exc: Exception) -> None:
        print_error(f"line {lineno}: the {args.filter} filter failed: {exc}")

    def with_waypoint(line: dict) -> dict:
        if waypoints is not None:
            line["next_waypoint"] = tracker.next_waypoint(map=waypoints,
                                                          policy=args.policy).tolist()
        return line

    def record(line: str, est: Any) -> None:
        if mcap is not None:
            mcap.step(line, est)

    end, status, lineno = track_loop(chosen, next_line, refused, out, fail, with_waypoint,
                                     record)
    if mcap is not None:  # the run so far, also after an interruption or a failure
        mcap.finish()
    summary = {**chosen.summary(), "lines": lineno, "end": end}
    out.write(json.dumps({"summary": summary}, allow_nan=False) + "\n")
    out.flush()
    return status


def add_radio_arguments(p: argparse.ArgumentParser) -> None:
    """The ``radio`` sub-commands."""
    sub = p.add_subparsers(dest="radio_command", metavar="ACTION", parser_class=Parser)
    s = sub.add_parser("simulate", help="simulate a scenario and write a log (CSV + JSON)")
    s.add_argument("--scenario", default="nlos", help="los, nlos or a scenario file")
    s.add_argument("--seed", type=nonneg_int, default=1)
    s.add_argument("--out", required=True, help="the CSV log to write (side file: .json)")
    s.add_argument("--every-source", action="store_true",
                   help="every robot reads every source (a source column in the log)")
    s.set_defaults(_radio=_simulate)
    loc = sub.add_parser("localize", help="localise each robot's source from a log")
    add_log_arguments(loc)
    loc.add_argument("--filter", default="gmf", help="filter name (default: %(default)s)")
    loc.add_argument("--particles", type=int, default=3000)
    loc.add_argument("--seed", type=nonneg_int, default=1)
    loc.add_argument("--robot", default=None, help="comma-separated robot ids (default: all)")
    loc.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                     help="a filter option, e.g. mi_bound=project (repeatable)")
    loc.add_argument("--model", default=None, help=MODEL_HELP)
    loc.add_argument("--prior-std", type=float, default=30.0,
                     help="prior std (m) around the first position when the log has no prior")
    add_offset_arguments(loc)
    add_area_arguments(loc)
    loc.add_argument("--out", required=True, help="output directory")
    loc.add_argument("--fuse", action="store_true",
                     help="one filter per source from every robot's readings of it "
                          "(default: each robot localises its own source alone)")
    loc.add_argument("--json", action="store_true", help="print the JSON summary")
    add_mcap_argument(loc)
    loc.set_defaults(_radio=_localize)
    cal = sub.add_parser("calibrate", help="fit the radio model to a log with known sources")
    add_log_arguments(cal)
    cal.add_argument("--robot", default=None, help="comma-separated robot ids (default: all)")
    cal.add_argument("--per-source-offset", action="store_true",
                     help="shift each source's readings by its own intercept first (a model "
                          "of an average radio, for --estimate-offset)")
    cal.add_argument("--out", default="model.json",
                     help="the model file to write (default: %(default)s)")
    cal.add_argument("--json", action="store_true", help="print the model file")
    cal.set_defaults(_radio=_calibrate)
    ev = sub.add_parser("evaluate", help="every filter on a real data set, leave-one-out")
    ev.add_argument("dataset", help="kolakowski-ble-flat, danis-ble-tracks, "
                    "powder-frs-walking, or a CSV log with its truth (side file or --truth)")
    ev.add_argument("--truth", default=None, help="CSV log: JSON truth file")
    ev.add_argument("--sentinel", type=float, action="append", default=[], metavar="VALUE",
                    help="CSV log: a reading value that means 'no reading' (repeatable)")
    ev.add_argument("--data-root", default=None,
                    help="folder of the data sets (default: $GMFLOC_REAL_DATA, else the "
                         "folder shared/data/real beside the repository)")
    ev.add_argument("--filters", default="gmf,pf,pgm-ds,pgm-du",
                    help="comma-separated filters (default: %(default)s)")
    ev.add_argument("--particles", type=int, default=3000, help="N (default: %(default)s)")
    ev.add_argument("--seed", type=nonneg_int, default=1)
    ev.add_argument("--protocol", choices=("loo", "generic"), default="loo",
                    help="loo: calibrate on the other sources; generic: no calibration "
                         "(needs --estimate-offset) (default: %(default)s)")
    ev.add_argument("--estimate-offset", action="store_true",
                    help="estimate each source's SNR offset online (state x, y, b)")
    ev.add_argument("--sources", default=None, help="comma-separated source ids (default: all)")
    ev.add_argument("--runs", default=None,
                    help="comma-separated test runs (default: the data set's test runs)")
    ev.add_argument("--option", action="append", default=[], metavar="FILTER.KEY=VALUE",
                    help="a filter option (repeatable)")
    ev.add_argument("--out", default=None,
                    help="output directory: results.json, table.md and figures")
    ev.add_argument("--no-figures", action="store_true", help="no figures in --out")
    ev.add_argument("--json", action="store_true", help="print the JSON report")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.add_argument("--workers", type=int, default=None,
                    help="processes, one source each at a time (default: CPU count); the "
                         "numbers do not depend on it")
    ev.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    add_area_arguments(ev, robust=False)
    ev.set_defaults(_radio=_evaluate)
    b = sub.add_parser("bench", help="the paper's Tables V/VI on simulated scenarios")
    b.add_argument("--scenario", default="both", help="los, nlos, both, or a scenario file")
    b.add_argument("--fusion", choices=("independent", "joint", "decentralised"),
                   default="independent",
                   help="independent: each robot its own source (the paper); joint: one "
                        "filter per source from every robot's readings; decentralised: each "
                        "robot fuses what reaches it over the link (default: %(default)s)")
    b.add_argument("--link-drop", type=float, default=0.0, metavar="P",
                   help="decentralised: probability a reading sent to another robot is lost")
    b.add_argument("--link-delay", type=float, default=0.0, metavar="S",
                   help="decentralised: largest link delay (s; uniform), also the latency "
                        "window")
    b.add_argument("--bound", action="store_true",
                   help="add each scenario's posterior Cramér-Rao bound (results.json "
                        "bound.*, a '× bound' column, the curve in SCENARIO_error.png)")
    add_study_arguments(b, runs=20, out=None)
    b.set_defaults(_radio=run_bench_action)
    tr = sub.add_parser(
        "track", help="online tracking: JSON lines in (stdin), estimates out",
        description="Online tracking of one radio source. Input (stdin): one JSON object "
                    'a line, {"t": s, "x": m, "y": m, "snr": dB, "z": m}; "snr" absent or '
                    'null is a step without a reading, "z" (the robot\'s height) is optional, '
                    "other keys are ignored; t must not go backwards. Output (stdout): one "
                    'JSON line per accepted input, {"t", "k", "estimate": [x, y], "cov", '
                    '"n_components", "iteration_time_s", "measured", ...}, and at EOF or '
                    'Ctrl-C a last {"summary": {...}} line. A refused line is one '
                    '"gmfloc: line N: ..." message on stderr and is skipped.')
    tr.add_argument("--filter", default="gmf", help="filter name (default: %(default)s)")
    tr.add_argument("--particles", type=int, default=3000, help="N (default: %(default)s)")
    tr.add_argument("--seed", type=nonneg_int, default=1)
    tr.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="a filter option, e.g. branches=split (repeatable)")
    tr.add_argument("--model", default=None, help=MODEL_HELP)
    tr.add_argument("--prior-std", type=float, default=30.0,
                    help="prior std (m): around --prior-mean, else the first position")
    tr.add_argument("--prior-mean", default=None, metavar="X,Y",
                    help="prior mean (m) (default: the first robot position)")
    tr.add_argument("--max-gap", type=float, default=86_400.0, metavar="SECONDS",
                    help="refuse an input more than this far ahead of the last accepted "
                         "one (inf: no limit; default: one day)")
    tr.add_argument("--latency", type=float, default=0.0, metavar="SECONDS",
                    help="inputs naming a robot / source: how late (s) a robot's readings "
                         "may arrive and still be fused in time order (default: 0)")
    tr.add_argument("--map", default=None, metavar="FILE",
                    help="a ROS map YAML or a scenario file: add the next waypoint to drive "
                         "to ('next_waypoint': [x, y]) to every output line")
    tr.add_argument("--policy", default="info",
                    help="the search policy of --map: info, greedy or explore "
                         "(default: %(default)s)")
    add_offset_arguments(tr)
    add_area_arguments(tr)
    add_mcap_argument(tr)
    tr.set_defaults(_radio=_track)
    add_stress_action(sub)
    add_search_action(sub)


def run_radio(args: argparse.Namespace, argv: list[str]) -> int:
    """Run the ``radio`` action ``args`` names; return the exit status."""
    if getattr(args, "_radio", None) is None:
        raise UsageError(
            "radio: expected an action: simulate, localize, calibrate, evaluate, bench, track, "
            "stress or search"
        )
    return args._radio(args, argv)
