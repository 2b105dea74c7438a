"""The posterior Cramér–Rao bound of the radio study (``gmfloc radio bench --bound``).

Per (run, robot) pair the bound on the position RMSE (:func:`gmfloc.metrics.pcrb`) along
that run's robot track: the source drawn from the scenario's prior (the filters' prior, the
exploration area), *static* as the simulator's sources are (the model's random walk
``q_var`` replaced by 10⁻¹² m²), a reading's information from the filters' radio model
(its LOS/NLOS mixture and outlier component, :meth:`gmfloc.models.radio.RadioSNR.score`) at
every step with a reading. The simulator's shadowing and fading are not the model's, so the
bound is the one of a world in which the filters' model were exact.

The run's data are simulated again from its seed (the runs' checkpoints do not depend on
``--bound``, so a study resumed with ``--bound`` gets it). Over a scenario's pairs
(:func:`add_scenario_bound`): ``bound.rmse_m[k]`` = ``sqrt(mean over pairs of b_k²)``
(``k = 1 …``, pairs of different lengths counted while they last), ``bound.terminal_m`` the
same at each pair's last step and ``bound.time_avg_m`` the mean of ``rmse_m``; each filter
gains the same statistics of its own errors (``terminal_rmse_m``, ``armse_m``: RMSE, not
the table's mean error) and their ratios to the bound (``terminal_x_bound``,
``armse_x_bound``).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gmfloc.files import floats
from gmfloc.metrics.pcrb import DEFAULT_TRAJECTORIES, pcrb
from gmfloc.models.radio import RadioSNR
from gmfloc.studies.common import add_bound_ratios, bound_seed, data_seed

__all__ = ["BOUND_TRAJECTORIES", "STATIC_Q_VAR", "add_scenario_bound", "pair_bounds"]

#: true source positions the expectations are taken over, per pair
BOUND_TRAJECTORIES = DEFAULT_TRAJECTORIES

#: the random walk of a static source (the smallest ``q_var`` the model accepts), m²
STATIC_Q_VAR = 1e-12


def pair_bounds(
    scenario: str,
    seed_seq: np.random.SeedSequence,
    model_params: Mapping[str, Any] | None = None,
    n_trajectories: int | None = None,
) -> dict[str, np.ndarray]:
    """``{robot: b (K,)}``: the bound on the position RMSE after each of the robot's
    ``K`` steps in the run of ``seed_seq`` (module docstring)."""
    from gmfloc.radio.sim import load_scenario, simulate

    n_trajectories = BOUND_TRAJECTORIES if n_trajectories is None else int(n_trajectories)
    sc = load_scenario(scenario)
    log = simulate(sc, np.random.default_rng(data_seed(seed_seq))).log
    model = RadioSNR(**{**dict(model_params or {}), "q_var": STATIC_Q_VAR})
    rng = np.random.default_rng(bound_seed(seed_seq))
    out = {}
    for robot in log.robots():
        track = log.track(robot)
        K = len(track)
        contexts = [track.xy[0], *track.xy]  # step k reads at row k − 1
        measured = [False, *np.isfinite(track.snr)]
        b = pcrb(model, sc.prior_mean(), sc.prior_cov(), K, rng,
                 n_trajectories=n_trajectories, contexts=contexts, measured=measured)
        out[robot] = b.rmse([0, 1])[1:]
    return out


def _rms_over_pairs(rows: Sequence[np.ndarray]) -> tuple[np.ndarray, float]:
    """``(sqrt(mean over pairs of r_k²) per step, the same of each pair's last value)``."""
    K = max(len(r) for r in rows)
    M = np.full((len(rows), K), np.nan)
    for j, r in enumerate(rows):
        M[j, : len(r)] = r
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a step no pair reached
        per_step = np.sqrt(np.nanmean(M * M, axis=0))
    last = np.array([r[-1] for r in rows], dtype=float)
    return per_step, float(np.sqrt(np.mean(last * last)))


def add_scenario_bound(
    summary: dict[str, Any],
    scenario: str,
    runs: Sequence[tuple[int, np.random.SeedSequence]],
    model_params: Mapping[str, Any] | None = None,
    n_trajectories: int | None = None,
) -> dict[str, Any]:
    """``summary`` (one scenario of the radio report) with ``bound`` and each filter's
    RMSE statistics and ratios (module docstring). ``runs``: ``(run index, seed)`` of the
    runs in ``summary["pairs"]``."""
    n_trajectories = BOUND_TRAJECTORIES if n_trajectories is None else int(n_trajectories)
    seeds = dict(runs)
    cache: dict[int, dict[str, np.ndarray]] = {}
    rows = []
    for pair in summary["pairs"]:
        run = int(pair["run"])
        if run not in cache:
            cache[run] = pair_bounds(scenario, seeds[run], model_params, n_trajectories)
        rows.append(cache[run][pair["robot"]])
    curve, terminal = _rms_over_pairs(rows)
    time_avg = float(np.nanmean(curve))
    summary["bound"] = {"rmse_m": floats(curve), "terminal_m": terminal,
                        "time_avg_m": time_avg, "trajectories": int(n_trajectories),
                        "q_var": STATIC_Q_VAR}
    for name, m in summary["filters"].items():
        tracks = [np.asarray([np.nan if v is None else v for v in row], dtype=float)
                  for row in summary["detail"][name]["error_tracks_k"]]
        tracks = [t[np.isfinite(t)] for t in tracks]
        f_curve, f_terminal = _rms_over_pairs(tracks)
        m["terminal_rmse_m"] = f_terminal
        m["armse_m"] = float(np.nanmean(f_curve))
        add_bound_ratios(m, terminal, time_avg)
    return summary
