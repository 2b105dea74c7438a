"""Building simulator: the ground truth for robotic radio-source localisation.

Robots explore a building along A*-planned waypoint tours at ≈ 1 m/s and read the SNR
(dB, 1 Hz) of a hidden 5 GHz radio. The physics is deliberately richer than the filters'
bimodal log-linear model: multi-wall log-distance path loss with per-wall losses, spatially
correlated shadowing, Rician (LOS) / Rayleigh (NLOS) fading, whole-dB readings and missing
readings below the noise floor::

    import numpy as np
    from gmfloc.radio.sim import load_scenario, simulate

    sc = load_scenario("nlos")                     # or "los", or a .json / .yaml path
    res = simulate(sc, np.random.default_rng(1))   # res.log is a gmfloc.radio.logs.RadioLog
    res.log.track("r1"), res.los.mean()

Modules: :mod:`~gmfloc.radio.sim.floorplan` (walls, wall crossings, occupancy grid, ROS maps),
:mod:`~gmfloc.radio.sim.propagation` (the SNR equations), :mod:`~gmfloc.radio.sim.route` (A* and the
exploration tour), :mod:`~gmfloc.radio.sim.scenario` (the scenario schema and :func:`simulate`).
"""

from gmfloc.radio.sim.floorplan import FloorPlan, load_occupancy_map
from gmfloc.radio.sim.propagation import PropagationParams, snr_db
from gmfloc.radio.sim.route import astar, exploration_route
from gmfloc.radio.sim.scenario import (
    BUILTIN_SCENARIOS,
    Scenario,
    SimResult,
    load_scenario,
    simulate,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "FloorPlan",
    "PropagationParams",
    "Scenario",
    "SimResult",
    "astar",
    "exploration_route",
    "load_occupancy_map",
    "load_scenario",
    "simulate",
    "snr_db",
]
