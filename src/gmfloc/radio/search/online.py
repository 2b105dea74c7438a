"""Online waypoints: the next place a field robot should drive to, from its belief.

:class:`WaypointPlanner` is what :meth:`gmfloc.radio.tracking.Tracker.next_waypoint` and
``gmfloc radio track --map FILE --policy info`` use: a policy
(:mod:`~gmfloc.radio.search.policies`) on a map, asked for one robot's next waypoint
after each reading. The map (:func:`load_map`) is a :class:`~gmfloc.radio.sim.FloorPlan`,
a :class:`~gmfloc.radio.search.PlanningGrid`, a :class:`~gmfloc.radio.sim.Scenario`, or a
file: a ROS ``map_server`` YAML (it has an ``image`` key; the allowed area is the bounding
box of its free cells) or a scenario ``.json`` / ``.yaml``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gmfloc.errors import GmflocError
from gmfloc.filters import Mixture
from gmfloc.radio.search.grid import PlanningGrid
from gmfloc.radio.search.policies import Decision, RobotState, make_policy
from gmfloc.radio.sim import FloorPlan, Scenario, load_occupancy_map, load_scenario

__all__ = ["WaypointPlanner", "load_map"]


def load_map(spec: Any, resolution: float = 0.5, clearance: float = 0.3) -> PlanningGrid:
    """A :class:`PlanningGrid` from a map ``spec`` (module docstring)."""
    if isinstance(spec, PlanningGrid):
        return spec
    if isinstance(spec, Scenario):
        return PlanningGrid(spec.floorplan, spec.grid_resolution_m, spec.clearance_m)
    if isinstance(spec, FloorPlan):
        return PlanningGrid(spec, resolution, clearance)
    if not isinstance(spec, str | os.PathLike):
        raise GmflocError(f"map: expected a FloorPlan, a scenario or a map file, got "
                          f"{type(spec).__name__}")
    path = Path(spec)
    if path.suffix.lower() in (".yaml", ".yml") and path.is_file():
        import yaml

        try:
            doc = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise GmflocError(f"map: cannot read {path}: {exc}") from None
        if isinstance(doc, dict) and "image" in doc:
            return PlanningGrid(load_occupancy_map(path), resolution, clearance)
    return load_map(load_scenario(path), resolution, clearance)


class WaypointPlanner:
    """One robot's waypoints on ``map`` by ``policy`` (a registered name), with its own
    generator ``rng`` (a generator or an int seed; default seed 0) and the robot's
    ``speed_mps`` and reading rate ``rate_hz``; ``options`` the policy's."""

    def __init__(self, map: Any, policy: str = "info", rng: np.random.Generator | int = 0,
                 speed_mps: float = 1.0, rate_hz: float = 1.0, **options: float) -> None:
        self.grid = load_map(map)
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(rng)
        self.policy = make_policy(policy, self.grid, None, rng, speed_mps, rate_hz, **options)
        self.last: Decision | None = None

    def next(self, belief: Mixture, xy: ArrayLike, model: Any, tempering: Any = None
             ) -> Decision:
        """The :class:`Decision` of a robot at ``xy`` (m) whose source belief is ``belief``,
        under the measurement ``model``; ``tempering``: its filter's reading weights
        (:class:`~gmfloc.radio.search.RobotState`)."""
        self.policy.model = model
        self.last = self.policy.decide({0: belief},
                                       [RobotState("robot", xy, 0, tempering)])["robot"]
        return self.last
