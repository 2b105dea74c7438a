"""How fast is one filter step? ``gmfloc bench speed``: timings, a floor, peers.

For every filter (``gmf``, ``pf``, ``pgm-ds``, ``pgm-du``, ``ekf``, ``ukf``) on
the radio model (``n = 2``) and the blind tricyclist (``n = 7``), and every
size ``N`` (components / particles; PGM up to :data:`PGM_MAX_N`, EKF and UKF
have no ``N`` and are timed once, reported with ``N = 1``):

- **time per step** — the filter is initialised from a prior and stepped
  through a simulated sequence; each ``predict(k)`` + ``update(k, z_k)`` of a
  step *with a measurement* is timed with :func:`time.perf_counter` (the
  tricyclist's silent steps are run, untimed, in between). After
  ``warmup`` untimed steps, ``steps`` are timed (fewer for large ``N``:
  :func:`steps_for`); the result is the median and the IQR (75 % − 25 %
  quantile) in seconds. :func:`gmfloc.numerics.kernels.warm_up` runs first so that
  no compilation is timed.
- **floor** — in the same process, the time of one pass that only reads and
  writes the filter's arrays once: ``x + 0`` on ``(N, n)`` and ``P + 0`` on
  ``(N, n, n)`` (median over repeats). A filter's ``floor_ratio`` = median /
  floor says how many such passes a step costs: the memory-bandwidth yardstick
  that does not depend on the machine.
- **peak memory** — :mod:`tracemalloc`'s peak (NumPy's allocations are traced)
  over a separate short run (initialise + 2 steps), in MiB.
- **scaling exponent** — the least-squares slope of ``log t`` against ``log N``
  over ``N ≥ 1000`` (:func:`scaling_exponent`); 1 is linear.
- **peers** — the loop implementations of :mod:`gmfloc.studies.peers` on the
  radio model at ``N ≤ 3000`` against gmfloc's PF / GMF with the same options,
  reported as ``loop / gmfloc``. Stone Soup's particle predictor/updater
  (:func:`~gmfloc.studies.peers.make_stonesoup_pf`, systematic resampling every
  step, the radio model's likelihood as its measurement model) is a peer when
  ``stonesoup`` imports (``pip install gmfloc[peers]``), reported as ``Stone Soup /
  gmfloc PF`` at the same sizes; otherwise the report says ``"not installed"``.

Step data: radio — a source at :data:`RADIO_SOURCE`, a robot on a circle of
radius 20 m around the origin, one reading per step drawn from the model
(:meth:`~gmfloc.models.RadioSNR.simulate_readings`), prior ``N(p_1, 30² I)``
and the radio benchmark's filter options; tricyclist —
:meth:`~gmfloc.models.Tricyclist.simulate`, prior ``N(x̂0, P0)`` and the
tricyclist benchmark's options.

Duration: the default run (both models, six filters, sizes up to 100 000,
30 timed steps, peers) took about 8 minutes on the shared 2-core development
machine (about a minute when it was idle) — the 30 000-particle PGMs and the
100 000-component tricyclist GMF dominate;
``quick=True`` (``--quick``) runs tiny sizes in about two seconds. Python use::

    from gmfloc.studies.speed import run_speed, format_report
    report = run_speed(quick=True)
    print(format_report(report))
"""

from __future__ import annotations

import math
import platform
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gmfloc.errors import GmflocError
from gmfloc.filters.registry import available_filters, is_deterministic, make_filter
from gmfloc.filters.run import run_filter

__all__ = [
    "ALL_FILTERS",
    "DEFAULT_SIZES",
    "MODELS",
    "PGM_MAX_N",
    "QUICK_SIZES",
    "check_config",
    "floor_time",
    "format_report",
    "plot_speed",
    "run_speed",
    "scaling_exponent",
    "steps_for",
]

#: every registered filter, the deterministic ones (no N) last
ALL_FILTERS = tuple(sorted(available_filters(), key=is_deterministic))
MODELS = ("radio", "tricyclist")
DEFAULT_SIZES = (100, 300, 1000, 3000, 10_000, 30_000, 100_000)
QUICK_SIZES = (100, 300)
#: the largest N the PGM filters are timed at (DBSCAN is superlinear)
PGM_MAX_N = 30_000
#: the sizes the loop peers run at (they are slow)
PEER_SIZES = (100, 300, 1000, 3000)
RADIO_SOURCE = np.array([6.0, -4.0])
#: the measured steps the tricyclist sequence offers (282 steps, one shout in three)
_TRICYCLIST_MEASURED = 94


# --- configuration --------------------------------------------------------------
def check_config(
    filters: Sequence[str], models: Sequence[str], sizes: Sequence[int], steps: int, warmup: int
) -> None:
    """Raise :class:`GmflocError` for an unknown filter or model, or bad sizes / steps."""
    for name, seq, valid in (("filters", filters, ALL_FILTERS), ("models", models, MODELS)):
        if not seq:
            raise GmflocError(f"{name}: expected at least one of {','.join(valid)}")
        for v in seq:
            if v not in valid:
                raise GmflocError(f"{name}: unknown {name[:-1]} {v!r}; expected some of "
                                  f"{','.join(valid)}")
        if len(set(seq)) != len(seq):
            raise GmflocError(f"{name}: duplicate names in {','.join(seq)}")
    if not sizes:
        raise GmflocError("sizes: expected at least one size")
    for N in sizes:
        if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 2:
            raise GmflocError(f"sizes: expected integers >= 2, got {N!r}")
    if len(set(sizes)) != len(sizes):
        raise GmflocError("sizes: duplicate sizes")
    if steps < 1 or steps + warmup > _TRICYCLIST_MEASURED:
        raise GmflocError(f"steps: expected 1 … {_TRICYCLIST_MEASURED - warmup}, got {steps}")
    if warmup < 0:
        raise GmflocError(f"warmup: expected a non-negative integer, got {warmup}")


def steps_for(N: int, steps: int) -> int:
    """Timed steps at size ``N``: ``steps`` up to N = 3000, then ∝ 1/N, at least 5
    (or ``steps`` if smaller) — so that the large sizes do not dominate the run."""
    if N <= 3000:
        return steps
    return min(steps, max(5, steps * 3000 // N))


# --- the step data ----------------------------------------------------------------
class _Sequence:
    """A model, a prior and the measured steps ``(k, z, context)`` with the silent
    steps before each (``silent[j]`` predicts to run before measured step ``j``)."""

    def __init__(self, model: Any, mean: NDArray, cov: NDArray,
                 measured: list[tuple[int, NDArray, Any]], silent: list[list[int]]) -> None:
        self.model, self.mean, self.cov = model, mean, cov
        self.measured, self.silent = measured, silent


def _radio_sequence(n_steps: int, rng: np.random.Generator) -> _Sequence:
    from gmfloc.models.radio import RadioSNR

    model = RadioSNR()
    ang = 2 * np.pi * np.arange(1, n_steps + 1) / 60.0
    robot = 20.0 * np.column_stack([np.cos(ang), np.sin(ang)])
    zs = model.simulate_readings(RADIO_SOURCE, robot, rng)
    measured = [(k + 1, np.array([zs[k]]), robot[k]) for k in range(n_steps)]
    return _Sequence(model, robot[0].copy(), 30.0**2 * np.eye(2), measured,
                     [[] for _ in range(n_steps)])


def _tricyclist_sequence(rng: np.random.Generator) -> _Sequence:
    from gmfloc.models.tricyclist import P0, Tricyclist

    model = Tricyclist()
    _, zs = model.simulate(rng)
    mean = model.initial_mean(rng)
    measured, silent, pending = [], [], []
    for k in range(1, len(zs)):
        z = zs[k]
        if z is None or np.asarray(z).size == 0:
            pending.append(k)
            continue
        measured.append((k, np.asarray(z, dtype=float), None))
        silent.append(pending)
        pending = []
    return _Sequence(model, mean, np.asarray(P0, dtype=float), measured, silent)


def _sequence(model: str, n_steps: int, seed: int) -> _Sequence:
    rng = np.random.default_rng(seed)
    return _radio_sequence(n_steps, rng) if model == "radio" else _tricyclist_sequence(rng)


def _options(model: str, name: str) -> dict[str, Any]:
    if model == "radio":
        from gmfloc.radio.localize import DEFAULT_OPTIONS
    else:
        from gmfloc.studies.tricyclist import DEFAULT_OPTIONS
    return dict(DEFAULT_OPTIONS.get(name, {}))


def _make(name: str, seq: _Sequence, N: int, seed: int, options: dict[str, Any]) -> Any:
    filt = make_filter(name, seq.model, n_particles=N, rng=np.random.default_rng(seed),
                       **options)
    filt.initialize(seq.mean, seq.cov)
    return filt


def _time_filter(filt: Any, seq: _Sequence, warmup: int, steps: int) -> NDArray:
    """Per-step times (s) of ``steps`` measured steps after ``warmup`` untimed ones: the
    ``predict`` + ``update`` of each measured step (:func:`gmfloc.filters.run_filter`
    with ``estimate=False``), the silent steps before each run in between."""
    n = warmup + steps
    zs: dict[int, tuple[NDArray | None, Any]] = {}
    for j in range(n):
        for k in seq.silent[j]:
            zs[k] = (None, None)
        k, z, ctx = seq.measured[j]
        zs[k] = (z, ctx)
    first, last = min(zs), max(zs)
    run = run_filter(filt, (zs[k] for k in range(first, last + 1)), estimate=False,
                     first=first, warm_up=False)
    return run.seconds[run.measured][warmup:]


def _peak_mib(name: str, seq: _Sequence, N: int, seed: int, options: dict[str, Any]) -> float:
    """:mod:`tracemalloc` peak (MiB) of initialising and running 2 measured steps."""
    was = tracemalloc.is_tracing()
    if not was:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    try:
        filt = _make(name, seq, N, seed, options)
        _time_filter(filt, seq, 0, 2)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if not was:
            tracemalloc.stop()
    return max(peak - base, 0) / 2**20


def floor_time(N: int, n: int, repeats: int = 7) -> float:
    """Median time (s) of one read-and-write pass over the arrays of an ``N``-component,
    ``n``-state filter: ``x + 0`` (N, n) and ``P + 0`` (N, n, n)."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((N, n))
    P = rng.standard_normal((N, n, n))
    out = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        _ = x + 0
        _ = P + 0
        out.append(time.perf_counter() - t0)
    return float(np.median(out[1:]))


def scaling_exponent(
    Ns: Sequence[float], times: Sequence[float], min_N: float = 1000
) -> float | None:
    """Least-squares slope of ``log t`` vs ``log N`` over ``N ≥ min_N`` (None: < 2 points)."""
    pts = [(math.log(N), math.log(t)) for N, t in zip(Ns, times, strict=True)
           if N >= min_N and t is not None and t > 0 and math.isfinite(t)]
    if len({p[0] for p in pts}) < 2:
        return None
    a = np.array(pts)
    return float(np.polyfit(a[:, 0], a[:, 1], 1)[0])


# --- peers ------------------------------------------------------------------------
def _time_peers(sizes: Sequence[int], steps: int, seed: int) -> dict[str, Any]:
    """Loop PF / GMF vs gmfloc's PF / GMF (same options) on the radio model."""
    from gmfloc.studies import peers

    seq = _sequence("radio", steps + 1, seed)
    model = seq.model
    rows = []
    for N in sizes:
        row: dict[str, Any] = {"N": int(N)}
        for label, name, opts in (("pf", "pf", peers.SIR_OPTIONS),
                                  ("gmf", "gmf", peers.PAPER_GMF_OPTIONS)):
            filt = _make(name, seq, N, seed, dict(opts))
            t_vec = float(np.median(_time_filter(filt, seq, 1, steps)))
            rng = np.random.default_rng(seed)
            x = seq.mean + rng.standard_normal((N, 2)) @ np.linalg.cholesky(seq.cov).T
            if label == "pf":
                state: tuple[NDArray, NDArray] = (x, np.full(N, -math.log(N)))
            else:
                state = (x, np.broadcast_to(N ** (-0.4) * np.eye(2), (N, 2, 2)).copy())
            ts = []
            for j in range(steps):
                _, z, robot = seq.measured[j]
                t0 = time.perf_counter()
                if label == "pf":
                    state = peers.loop_sir_step(state[0], state[1], float(z[0]), robot, model, rng)
                else:
                    state = peers.loop_gmf_step(state[0], state[1], float(z[0]), robot, model, rng)
                ts.append(time.perf_counter() - t0)
            t_loop = float(np.median(ts))
            row[f"{label}_gmfloc_s"] = t_vec
            row[f"{label}_loop_s"] = t_loop
            row[f"{label}_ratio"] = t_loop / t_vec if t_vec > 0 else None
        rows.append(row)
    stone: Any = _time_stonesoup(rows, seq, steps, seed) if peers.stonesoup_available() \
        else "not installed"
    return {"loop": rows, "stonesoup": stone,
            "options": {"pf": peers.SIR_OPTIONS, "gmf": peers.PAPER_GMF_OPTIONS}}


def _time_stonesoup(rows: list[dict[str, Any]], seq: _Sequence, steps: int,
                    seed: int) -> dict[str, Any]:
    """Stone Soup's particle predictor/updater (:func:`gmfloc.studies.peers.
    make_stonesoup_pf`) on the radio steps, against gmfloc's PF with the same options
    (``pf_gmfloc_s`` of the loop rows): ``ratio`` = Stone Soup / gmfloc."""
    import stonesoup

    from gmfloc.studies import peers

    out = []
    for row in rows:
        N = row["N"]
        step, _ = peers.make_stonesoup_pf(seq.model, N, seq.mean, seq.cov, seed)
        ts = []
        for j in range(steps + 1):
            k, z, robot = seq.measured[j]
            t0 = time.perf_counter()
            step(k, float(z[0]), robot)
            if j:  # the first step is a warm-up
                ts.append(time.perf_counter() - t0)
        t_ss = float(np.median(ts))
        t_vec = row["pf_gmfloc_s"]
        out.append({"N": N, "stonesoup_s": t_ss, "gmfloc_s": t_vec,
                    "ratio": t_ss / t_vec if t_vec > 0 else None})
    return {"version": stonesoup.__version__, "filter": "pf", "rows": out}


# --- the study --------------------------------------------------------------------
def run_speed(
    filters: Sequence[str] = ALL_FILTERS,
    models: Sequence[str] = MODELS,
    sizes: Sequence[int] | None = None,
    steps: int | None = None,
    warmup: int = 3,
    seed: int = 1,
    peers: bool = True,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the speed benchmark; return the JSON-able report (see the module docstring)."""
    from gmfloc.numerics.kernels import ENABLED, warm_up

    sizes = list(sizes if sizes is not None else (QUICK_SIZES if quick else DEFAULT_SIZES))
    steps = int(steps if steps is not None else (3 if quick else 30))
    warmup = 1 if quick else int(warmup)
    check_config(list(filters), list(models), sizes, steps, warmup)
    sizes = sorted(int(N) for N in sizes)
    min_N = 0 if quick else 1000  # quick: fit whatever sizes there are
    warm_up()
    results: list[dict[str, Any]] = []
    exponents: dict[str, dict[str, float | None]] = {}
    for model in models:
        seq = _sequence(model, warmup + steps, seed)
        n = seq.model.n
        floors: dict[int, float] = {}
        exponents[model] = {}
        for name in filters:
            opts = _options(model, name)
            if is_deterministic(name):
                Ns = [1]
            elif name.startswith("pgm"):
                Ns = [N for N in sizes if N <= PGM_MAX_N]
            else:
                Ns = sizes
            for N in Ns:
                if progress is not None:
                    progress(f"{model} {name} N={N}")
                if N not in floors:
                    floors[N] = floor_time(N, n)
                row: dict[str, Any] = {"model": model, "filter": name, "N": N}
                try:
                    filt = _make(name, seq, N, seed, opts)
                    t = _time_filter(filt, seq, warmup, steps_for(N, steps))
                    med = float(np.median(t))
                    q25, q75 = np.quantile(t, [0.25, 0.75])
                    peak = _peak_mib(name, seq, N, seed, opts)
                except (GmflocError, np.linalg.LinAlgError, ValueError) as exc:
                    row.update(median_s=None, iqr_s=None, floor_s=floors[N], floor_ratio=None,
                               peak_mib=None, steps=0, error=" ".join(str(exc).split()))
                else:
                    row.update(median_s=med, iqr_s=float(q75 - q25), floor_s=floors[N],
                               floor_ratio=med / floors[N] if floors[N] > 0 else None,
                               peak_mib=peak, steps=int(t.size))
                results.append(row)
            if not is_deterministic(name):
                mine = [r for r in results if r["model"] == model and r["filter"] == name]
                exponents[model][name] = scaling_exponent(
                    [r["N"] for r in mine],
                    [r["median_s"] if r["median_s"] is not None else math.nan for r in mine],
                    min_N=min_N)
    peer_report: dict[str, Any] = {}
    if peers:
        if progress is not None:
            progress("peers (loop PF / GMF on the radio model)")
        peer_sizes = list(QUICK_SIZES[:1] if quick else PEER_SIZES)
        peer_report = _time_peers(peer_sizes, 2 if quick else 5, seed)
    config = {
        "filters": list(filters), "models": list(models), "sizes": sizes, "steps": steps,
        "warmup": warmup, "seed": int(seed), "quick": bool(quick), "peers": bool(peers),
        "pgm_max_n": PGM_MAX_N, "exponent_min_n": min_N, "kernels": "numba" if ENABLED else "numpy",
        "python": platform.python_version(), "numpy": np.__version__,
        "machine": platform.machine(), "processor": platform.processor() or None,
    }
    return {"config": config, "results": results, "exponents": exponents, "peers": peer_report}


# --- output -----------------------------------------------------------------------
def _fmt(v: float | None, scale: float = 1.0, spec: str = ".3g") -> str:
    return "—" if v is None else format(v * scale, spec)


def format_report(report: dict[str, Any]) -> str:
    """The printed tables: one per model, then exponents and peer ratios."""
    from gmfloc.studies.common import markdown_table

    parts = []
    for model in report["config"]["models"]:
        rows = [["filter", "N", "median ms", "IQR ms", "× floor", "peak MiB"]]
        for r in report["results"]:
            if r["model"] == model:
                rows.append([r["filter"], str(r["N"]), _fmt(r["median_s"], 1e3),
                             _fmt(r["iqr_s"], 1e3), _fmt(r["floor_ratio"], 1.0, ".0f"),
                             _fmt(r["peak_mib"], 1.0, ".2f")])
        parts.append(f"## {model}: time per predict+update step\n\n{markdown_table(rows)}\n\n"
                     "× floor: the step's median time over that of one pass reading and "
                     "writing the belief's arrays once (means (N, n), covariances (N, n, n)) "
                     "— how many memory passes a step costs.")
        ex = report["exponents"].get(model, {})
        if report["config"].get("quick"):  # two tiny sizes: a slope would mean nothing
            parts.append("scaling exponent: not fitted with --quick (sizes "
                         f"{', '.join(map(str, report['config']['sizes']))} are too small; "
                         "run without --quick for the fit over N ≥ 1000)")
        elif ex:
            lo = report["config"]["exponent_min_n"]
            parts.append(f"scaling exponent (N ≥ {lo}): " + ", ".join(
                f"{k} {_fmt(v, 1.0, '.2f')}" for k, v in ex.items()))
    peers = report.get("peers") or {}
    if peers:
        rows = [["N", "pf loop ms", "pf gmfloc ms", "pf ratio",
                 "gmf loop ms", "gmf gmfloc ms", "gmf ratio"]]
        for r in peers["loop"]:
            rows.append([str(r["N"]), _fmt(r["pf_loop_s"], 1e3), _fmt(r["pf_gmfloc_s"], 1e3),
                         _fmt(r["pf_ratio"], 1.0, ".1f"), _fmt(r["gmf_loop_s"], 1e3),
                         _fmt(r["gmf_gmfloc_s"], 1e3), _fmt(r["gmf_ratio"], 1.0, ".1f")])
        parts.append("## peers (radio): per-particle loop vs gmfloc, ratio = loop / gmfloc\n\n"
                     + markdown_table(rows))
        stone = peers["stonesoup"]
        if isinstance(stone, dict):
            rows = [["N", "Stone Soup ms", "gmfloc pf ms", "ratio"]]
            for r in stone["rows"]:
                rows.append([str(r["N"]), _fmt(r["stonesoup_s"], 1e3), _fmt(r["gmfloc_s"], 1e3),
                             _fmt(r["ratio"], 1.0, ".1f")])
            parts.append(f"## peers (radio): Stone Soup {stone['version']} particle "
                         "predictor/updater vs gmfloc PF, ratio = Stone Soup / gmfloc\n\n"
                         + markdown_table(rows))
        else:
            parts.append(f"Stone Soup: {stone}")
    return "\n\n".join(parts) + "\n"


def plot_speed(report: dict[str, Any], path: Any) -> Any:
    """``speed.png``: one panel per model, time per step vs N (log-log), one line per filter
    (EKF/UKF, which have no N, as horizontal dashed lines)."""
    from gmfloc.figures import new_axes, save_figure

    models = report["config"]["models"]
    fig, axes = new_axes(nrows=len(models), height=3.8 * len(models))
    for ax, model in zip(axes, models, strict=True):
        n_flat = 0  # deterministic filters drawn so far (alternate grey and black)
        for name in report["config"]["filters"]:
            pts = [(r["N"], r["median_s"]) for r in report["results"]
                   if r["model"] == model and r["filter"] == name and r["median_s"]]
            if not pts:
                continue
            if name in available_filters() and is_deterministic(name):
                ax.axhline(pts[0][1], linestyle="--", linewidth=1.0, label=f"{name} (no N)",
                           color=("grey", "black")[n_flat % 2])
                n_flat += 1
                continue
            a = np.array(pts, dtype=float)
            ax.plot(a[:, 0], a[:, 1], marker="o", linewidth=1.3, label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel("time per step (s)")
        ax.set_title(f"{model}: predict + update time vs N")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        ax.tick_params(labelbottom=True)
        ax.set_xlabel("N (components / particles)")
    return save_figure(fig, path)
