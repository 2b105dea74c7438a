"""Building simulator: the ground truth for robotic radio-source localisation (SPEC §3.5).

Robots explore a building along A*-planned waypoint tours at ≈ 1 m/s and read the SNR
(dB, 1 Hz) of a hidden 5 GHz radio. The physics is deliberately richer than the filters'
bimodal log-linear model: multi-wall log-distance path loss with per-wall losses, spatially
correlated shadowing, Rician (LOS) / Rayleigh (NLOS) fading, whole-dB readings and missing
readings below the noise floor::

    import numpy as np
    from gmfloc.sim import load_scenario, simulate

    sc = load_scenario("nlos")                     # or "los", or a .json / .yaml path
    res = simulate(sc, np.random.default_rng(1))   # res.log is a gmfloc.io.RadioLog
    res.log.track("r1"), res.los.mean()

Modules: :mod:`~gmfloc.sim.floorplan` (walls, wall crossings, occupancy grid, ROS maps),
:mod:`~gmfloc.sim.propagation` (the SNR equations), :mod:`~gmfloc.sim.route` (A* and the
exploration tour), :mod:`~gmfloc.sim.scenario` (the scenario schema and :func:`simulate`).
"""

from gmfloc.sim.floorplan import FloorPlan, load_occupancy_map
from gmfloc.sim.propagation import PropagationParams, snr_db
from gmfloc.sim.route import astar, exploration_route
from gmfloc.sim.scenario import BUILTIN_SCENARIOS, Scenario, SimResult, load_scenario, simulate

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
