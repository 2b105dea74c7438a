"""``gmfloc radio bench`` and ``gmfloc demo``: the radio study, run or resumed.

Both run :func:`gmfloc.studies.radio.run_radio_bench` on the Monte Carlo harness with a
crash-safe checkpoint in ``OUT/.runs`` (held under its lock from the start), write the
report (:func:`gmfloc.studies.radio_report.write_report`) and remove the checkpoint;
``--resume OUT`` continues an interrupted one with its saved settings.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any

from gmfloc.cli.common import (
    CHECKPOINT_DIR,
    PROG,
    UsageError,
    check_out_dir,
    check_saved_setup,
    check_study_size,
    command_line,
    explicit_options,
    filter_options_from_cli,
    finish_study,
    lock_study,
    manifest_file,
    new_dirs,
    option_out_conflicts,
    refuse_conflicts,
    refuse_unfinished,
    require_positive,
    resume_manifest,
    run_checkpointed,
    run_conflicts,
    same_json,
    saved_command,
    saved_fields,
    split_names,
)
from gmfloc.cli.radio_inputs import (
    add_study_arguments,
    load_model,
)
from gmfloc.errors import GmflocError

__all__ = ["add_demo_arguments", "run_bench_action", "run_demo"]


# --- bench -----------------------------------------------------------------------
_SCENARIO_SETS = {"both": ["los", "nlos"]}


def _bench_resume_config(
    args: argparse.Namespace, argv: list[str], scenarios: list[str],
    held: contextlib.ExitStack,
) -> tuple[Path, dict[str, Any], Any, str]:
    """``(out, config, model, command)`` of the study ``--resume`` continues (its lock
    taken into ``held``); explicitly given study options must agree with it, and a
    manifest of the wrong shape is bad input."""
    from gmfloc.radio.sim import load_scenario
    from gmfloc.studies.common import study_model
    from gmfloc.studies.radio import validate_setup

    out, manifest = resume_manifest(args.resume, "radio", held)
    path = manifest_file(out, "radio")
    cfg = saved_fields(manifest.get("config"), path, {
        "scenarios": list, "filters": list, "particles": int, "runs": int, "seed": int,
        "options": dict, "model_params": dict})
    if not (1 <= len(cfg["scenarios"]) <= 64
            and all(isinstance(x, str) and 0 < len(x) <= 4096 for x in cfg["scenarios"])
            and all(isinstance(k, str) for k in cfg["model_params"])):
        raise UsageError(f"--resume: {path} is not a usable study manifest "
                         f"(bad 'scenarios' or 'model_params')")
    check_saved_setup(cfg, path)
    try:
        plan = load_scenario(cfg["scenarios"][0]).floorplan
    except GmflocError as exc:
        raise UsageError(f"--resume: {path}: scenario: {exc}") from None

    def model_of(params: dict) -> Any:
        return study_model(params, plan)

    fusion = manifest["config"].get("fusion") or {"mode": "independent"}
    if not (isinstance(fusion, dict) and isinstance(fusion.get("mode"), str)):
        raise UsageError(f"--resume: {path} is not a usable study manifest (bad 'fusion')")
    cfg["fusion"] = fusion
    meta = manifest.get("meta")
    cfg["bound"] = isinstance(meta, dict) and meta.get("bound") is True
    given = explicit_options(args, argv)
    conflicts = []
    if "scenario" in given and scenarios != cfg["scenarios"]:
        conflicts.append(f"--scenario {args.scenario} "
                         f"(the study's: {','.join(cfg['scenarios'])})")
    conflicts += run_conflicts(args, given, cfg)
    if "model" in given:
        try:
            given_params = {**load_model(args.model)[1],
                            **({"walls": True} if cfg["model_params"].get("walls") else {})}
            same = same_json(model_of(given_params).to_dict(),
                             model_of(cfg["model_params"]).to_dict())
        except (GmflocError, TypeError, UsageError):
            same = False
        if not same:
            conflicts.append(f"--model {args.model} (the study's parameters: "
                             f"{json.dumps(cfg['model_params'])})")
    conflicts += option_out_conflicts(
        args, given, cfg, out,
        lambda opts: validate_setup(cfg["filters"], cfg["particles"], opts,
                                    model_of(cfg["model_params"])),
        (GmflocError, TypeError, UsageError),
    )
    refuse_conflicts(out, conflicts)
    try:
        model = model_of(cfg["model_params"])
    except (GmflocError, TypeError) as exc:
        raise UsageError(f"--resume: {path}: model parameters: {exc}") from None
    return out, cfg, model, saved_command(manifest, argv)


def _bench_like(args: argparse.Namespace, argv: list[str], scenarios: list[str],
                title: str) -> int:
    """``radio bench`` and ``demo``: run (or resume) a study of ``scenarios``, holding
    the lock of ``OUT/.runs`` from its start to its end."""
    require_positive("workers", args.workers)
    with contextlib.ExitStack() as held:
        return _bench_held(args, argv, scenarios, title, held)


def _bench_held(args: argparse.Namespace, argv: list[str], scenarios: list[str],
                title: str, held: contextlib.ExitStack) -> int:
    from gmfloc.radio.localize import validate_setup
    from gmfloc.radio.sim import load_scenario
    from gmfloc.studies.checkpoints import completed_runs
    from gmfloc.studies.montecarlo import default_workers
    from gmfloc.studies.radio import (
        format_table,
        run_radio_bench,
        scenario_checkpoint_dir,
    )
    from gmfloc.studies.radio_fusion import check_fusion
    from gmfloc.studies.radio_report import write_report

    me = args._study_parser.prog  # "gmfloc radio bench" or "gmfloc demo"
    resume = args.resume is not None
    if resume:
        out, cfg, model, command = _bench_resume_config(args, argv, scenarios, held)
        scenarios, filters = cfg["scenarios"], cfg["filters"]
        particles, runs, seed = cfg["particles"], cfg["runs"], cfg["seed"]
        options, model_params = cfg["options"], cfg["model_params"]
        fusion = (cfg["fusion"]["mode"], cfg["fusion"].get("link_drop", 0.0),
                  cfg["fusion"].get("link_delay", 0.0))
        bound = cfg["bound"] or getattr(args, "bound", False)
    else:
        require_positive("particles", args.particles)
        require_positive("runs", args.runs)
        check_study_size(args.particles, args.runs)
        if args.out is None:
            raise UsageError("--out: the output directory is required (or --resume DIR)")
        filters = split_names(args.filters)
        particles, runs, seed = args.particles, args.runs, args.seed
        options = filter_options_from_cli(args.option)
        out = Path(args.out)
        model, model_params = load_model(getattr(args, "model", None))
        if getattr(args, "walls", False):
            model_params = {**model_params, "walls": True}
        command = command_line(argv)
        fusion = (getattr(args, "fusion", "independent"), getattr(args, "link_drop", 0.0),
                  getattr(args, "link_delay", 0.0))
        bound = getattr(args, "bound", False)
    check_out_dir(out)
    try:
        for s in scenarios:
            load_scenario(s)
        options = validate_setup(filters, particles, options, model)
        check_fusion(*fusion)
        if bound and fusion[0] != "independent":
            raise GmflocError(f"--bound: the bound is computed for the independent study only "
                              f"(not --fusion {fusion[0]})")
        if bound and model_params.get("walls"):
            raise GmflocError("--bound: the bound is computed for the paper's model (not "
                              "--walls)")
    except GmflocError as exc:
        raise UsageError(str(exc)) from None
    ckpt = out / CHECKPOINT_DIR
    made = new_dirs(out)
    if not resume:
        lock_study(held, ckpt, create=True)  # before anything is read or written there
        refuse_unfinished(out, me, "radio")
    workers = args.workers if args.workers is not None else default_workers()
    if resume and not args.no_progress:
        done = sum(len(completed_runs(scenario_checkpoint_dir(ckpt, scenarios, j)))
                   for j in range(len(scenarios)))
        print(f"{PROG}: resuming {out}: {done} of {runs * len(scenarios)} runs done",
              file=sys.stderr)
    result, status = run_checkpointed(
        lambda: run_radio_bench(
            scenarios, filters, n_particles=particles, n_runs=runs, seed=seed,
            workers=workers, scheduler=args.scheduler, options=options,
            model_params=model_params, progress=not args.no_progress,
            checkpoint_dir=ckpt, checkpoint_meta={"command": command, "bound": bound},
            fusion=fusion[0], link_drop=fusion[1], link_delay=fusion[2], bound=bound,
        ), ckpt, out, me, made, resume)
    if status is not None:
        return status
    report, captures = result
    report["config"]["command"] = command
    for f in report["failed_runs"]:
        print(f"{PROG}: scenario {f['scenario']} run {f['run']} failed (seed {f['seed']}): "
              f"{f['error']}", file=sys.stderr)
    table = format_table(report)
    t0 = time.perf_counter()
    return finish_study(
        args, out, ckpt, me, lambda: write_report(out, report, captures, table, command,
                                                  title=title),
        report, table, lambda: f"study {report['config']['study_wall_s']:.1f} s, figures "
                               f"{time.perf_counter() - t0:.1f} s; written to {out}",
    )


def run_bench_action(args: argparse.Namespace, argv: list[str]) -> int:
    """``gmfloc radio bench``: the paper's radio study on ``--scenario``."""
    scenarios = _SCENARIO_SETS.get(args.scenario, [args.scenario])
    return _bench_like(args, argv, scenarios, "Radio source localisation benchmark")


# --- demo ------------------------------------------------------------------------
def add_demo_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="nlos", help="scenario (default: %(default)s)")
    add_study_arguments(p, runs=2, out="results/demo")


def run_demo(args: argparse.Namespace, argv: list[str]) -> int:
    """The README's main job: the ``nlos`` scenario, the four filters, all figures."""
    return _bench_like(args, argv, [args.scenario], "gmfloc demo")
