"""``gmfloc radio search``: the autonomous-search study, run or resumed.

::

    gmfloc radio search --scenario los|nlos|both|FILE --policy info,greedy,explore \\
        --robots 2 --runs 20 --particles 3000 --out DIR [--json] [--workers W] \\
        [--scheduler tcp://host:port] [--resume DIR] [--filter gmf] [--speed 1.0] \\
        [--max-time 600] [--found-area 4] [--hold 10] [--replan 5] [--model FILE]

Runs :func:`gmfloc.studies.search.run_search_study` on the Monte Carlo harness with a
crash-safe checkpoint in ``OUT/.runs`` (held under its lock from the start), writes the
report folder (:func:`gmfloc.studies.search_report.write_report`: ``results.json``,
``table.md``, ``S_paths.png``, ``S_time_to_find.png``, ``S_search.gif``) and removes the
checkpoint; ``--resume OUT`` continues an interrupted study with its saved settings.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from pathlib import Path
from typing import Any

from gmfloc.cli.common import (
    CHECKPOINT_DIR,
    UsageError,
    check_out_dir,
    check_study_size,
    command_line,
    explicit_options,
    filter_options_from_cli,
    finish_study,
    lock_study,
    new_dirs,
    nonneg_int,
    refuse_conflicts,
    refuse_unfinished,
    require_positive,
    resume_manifest,
    run_checkpointed,
    saved_command,
    saved_fields,
    split_names,
)
from gmfloc.cli.radio_inputs import load_model

__all__ = ["add_search_action", "search_map"]

#: CLI flag → closed-loop setting (gmfloc.studies.search.DEFAULT_SETTINGS)
_SETTINGS = {"speed": "speed_mps", "max_time": "max_time_s", "found_area": "found_area_m2",
             "hold": "hold_s", "replan": "replan_s", "found_radius": "found_radius_m"}
#: the study options a resumed study keeps (given with --resume they must agree)
_KEPT = ("scenario", "policy", "robots", "runs", "particles", "seed", "filter", "option",
         "model", "walls", "fuse", *_SETTINGS)


def _scenarios(text: str) -> list[str]:
    return ["los", "nlos"] if text == "both" else split_names(text)


def _new_config(args: argparse.Namespace) -> dict[str, Any]:
    require_positive("particles", args.particles)
    require_positive("runs", args.runs)
    check_study_size(args.particles, args.runs)
    if args.out is None:
        raise UsageError("--out: the output directory is required (or --resume DIR)")
    require_positive("robots", args.robots)
    settings = {}
    for flag, key in _SETTINGS.items():
        v = getattr(args, flag)
        if not v > 0 or v == float("inf"):
            raise UsageError(f"--{flag.replace('_', '-')}: expected a positive number, got {v}")
        settings[key] = v
    options = filter_options_from_cli(args.option, default_filter=args.filter)
    _, model_params = load_model(args.model)
    if args.walls:
        model_params = {**model_params, "walls": True}
    return {"scenarios": _scenarios(args.scenario), "policies": split_names(args.policy),
            "filter": args.filter, "particles": args.particles, "runs": args.runs,
            "seed": args.seed, "robots": args.robots, "settings": settings,
            "options": options.get(args.filter, {}), "model_params": model_params,
            "fuse": args.fuse}


def _resume_config(args: argparse.Namespace, argv: list[str], held: contextlib.ExitStack
                   ) -> tuple[Path, dict[str, Any], str]:
    out, manifest = resume_manifest(args.resume, "search", held)
    path = out / CHECKPOINT_DIR / "search.json"
    cfg = saved_fields(manifest.get("config"), path, {
        "scenarios": list, "policies": list, "filter": str, "particles": int, "runs": int,
        "seed": int, "options": dict, "model_params": dict, "settings": dict})
    cfg["robots"] = manifest["config"].get("robots")
    cfg["fuse"] = bool(manifest["config"].get("fuse", False))
    check_study_size(cfg["particles"], cfg["runs"], where="--resume: ")
    given = explicit_options(args, argv) & set(_KEPT)
    refuse_conflicts(out, [f"--{g.replace('_', '-')}" for g in sorted(given)])
    cfg["options"] = cfg["options"].get(cfg["filter"], {})
    return out, cfg, saved_command(manifest, argv)


def _search(args: argparse.Namespace, argv: list[str]) -> int:
    require_positive("workers", args.workers)
    with contextlib.ExitStack() as held:
        return _search_held(args, argv, held)


def _search_held(args: argparse.Namespace, argv: list[str], held: contextlib.ExitStack) -> int:
    from gmfloc.studies.montecarlo import default_workers
    from gmfloc.studies.search import format_table, run_search_study
    from gmfloc.studies.search_report import write_report

    me = "gmfloc radio search"
    resume = args.resume is not None
    if resume:
        out, cfg, command = _resume_config(args, argv, held)
    else:
        cfg = _new_config(args)
        out, command = Path(args.out), command_line(argv)
    check_out_dir(out)
    ckpt = out / CHECKPOINT_DIR
    made = new_dirs(out)
    if not resume:
        lock_study(held, ckpt, create=True)
        refuse_unfinished(out, me, "search")
    result, status = run_checkpointed(
        lambda: run_search_study(
            cfg["scenarios"], cfg["policies"], n_particles=cfg["particles"], n_runs=cfg["runs"],
            seed=cfg["seed"], filter_name=cfg["filter"],
            workers=args.workers if args.workers is not None else default_workers(),
            scheduler=args.scheduler, options={cfg["filter"]: cfg["options"]},
            model_params=cfg["model_params"], settings=cfg["settings"],
            n_robots=cfg["robots"], fuse=cfg["fuse"], progress=not args.no_progress,
            checkpoint_dir=ckpt,
            checkpoint_meta={"command": command}), ckpt, out, me, made, resume)
    if status is not None:
        return status
    report, captures = result
    report["config"]["command"] = command
    table = format_table(report)
    t0 = time.perf_counter()
    return finish_study(
        args, out, ckpt, me, lambda: write_report(out, report, captures, table, command),
        report, table, lambda: f"study {report['config']['study_wall_s']:.1f} s, figures "
                               f"{time.perf_counter() - t0:.1f} s; written to {out}")


def add_search_action(sub: argparse._SubParsersAction) -> None:
    """Add the ``search`` action to the ``gmfloc radio`` sub-parsers ``sub``."""
    p = sub.add_parser("search", help="autonomous search: robots driven by the belief "
                                      "(closed-loop Monte Carlo study)")
    p.add_argument("--scenario", default="both", help="los, nlos, both, a scenario file, or "
                                                      "a comma-separated list")
    p.add_argument("--policy", default="info,greedy,explore",
                   help="comma-separated policies (default: %(default)s)")
    p.add_argument("--robots", type=int, default=2,
                   help="robots: the scenario's first N (default: %(default)s)")
    p.add_argument("--runs", type=int, default=20, help="Monte Carlo runs (default: %(default)s)")
    p.add_argument("--particles", type=int, default=3000, help="N (default: %(default)s)")
    p.add_argument("--filter", default="gmf", help="filter (default: %(default)s)")
    p.add_argument("--seed", type=nonneg_int, default=1, help="master seed")
    p.add_argument("--speed", type=float, default=1.0, help="robot speed, m/s (default: 1)")
    p.add_argument("--max-time", type=float, default=600.0,
                   help="the run's time limit, s (default: 600)")
    p.add_argument("--found-area", type=float, default=4.0,
                   help="a source is found when its 95%% region is below this, m² "
                        "(default: 4) ...")
    p.add_argument("--hold", type=float, default=10.0, help="... for this long, s (default: 10)")
    p.add_argument("--replan", type=float, default=5.0,
                   help="re-plan every this many s (info, greedy; default: 5)")
    p.add_argument("--found-radius", type=float, default=3.0,
                   help="a declaration farther than this from the source, m, is a false "
                        "find (default: 3)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a filter option (repeatable)")
    p.add_argument("--model", default=None, help="JSON file of RadioSNR parameters (on top "
                                                 "of the search's q_var = 0.05)")
    p.add_argument("--walls", action="store_true",
                   help="the filters' model knows the map's walls (gmfloc.models.walls: "
                        "their losses subtracted from the LOS line)")
    p.add_argument("--fuse", action="store_true",
                   help="every robot reads every source; one belief per source from all "
                        "their readings; a robot whose source is found helps with the next")
    p.add_argument("--workers", type=int, default=None, help="processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    p.add_argument("--out", default=None, help="output directory (required); finished runs "
                                               "are checkpointed in OUT/.runs/")
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the interrupted study in DIR with its saved settings")
    p.add_argument("--json", action="store_true", help="print the JSON report instead")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(_radio=_search, _study_parser=p)


def search_map(path: str, policy: str) -> Any:
    """The planning grid of ``--map`` (a ROS map YAML or a scenario file), the ``--policy``
    checked."""
    from gmfloc.radio.search import check_policy_names
    from gmfloc.radio.search.online import load_map

    check_policy_names([policy])
    return load_map(path)
