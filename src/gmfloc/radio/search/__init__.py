"""Autonomous search: robots that drive where the belief says they will learn most.

The paper's robots follow belief-blind exploration tours; here the estimate guides them.
Three layers, each usable alone::

    import numpy as np
    from gmfloc.radio.search import PlanningGrid, RobotState, make_policy
    from gmfloc.radio.sim import load_scenario

    sc = load_scenario("nlos")
    grid = PlanningGrid(sc.floorplan)                      # the map: free cells, A*, Dijkstra
    policy = make_policy("info", grid, model, np.random.default_rng(1))
    decisions = policy.decide({"s1": tracker.filter.belief},
                              [RobotState("r1", (29.0, 3.0), belief="s1")])
    decisions["r1"].goal, decisions["r1"].path            # waypoint and A* polyline (m)

- :mod:`~gmfloc.radio.search.grid` — :class:`PlanningGrid` (the occupancy grid of a floor
  plan, geodesic distances, shortest-path trees, A* routes) and :class:`Mover` (a robot
  driving a polyline at ``v/f`` metres per reading);
- :mod:`~gmfloc.radio.search.policies` — the policy registry :data:`POLICIES`
  (``explore``: the belief-blind tour; ``greedy``: to the belief's mean; ``info``: the
  expected information gain of the readings along the path per second of travel, with
  coordinated sequential-greedy choice for robots sharing a belief); the objective and its
  approximation are documented there;
- :mod:`~gmfloc.radio.search.stop` — the stop rule (a source is found when its 95 %
  region stays below ``found_area`` m² for ``hold_s`` s).

A policy takes beliefs (:class:`~gmfloc.filters.Mixture`) keyed by source and robot
states naming the belief they search with, so a joint belief fed by several robots'
readings plugs in unchanged. The closed-loop simulation and its Monte Carlo study are
:mod:`gmfloc.studies.search` (``gmfloc radio search``); online, a
:class:`~gmfloc.radio.tracking.Tracker` gives the next waypoint
(:meth:`~gmfloc.radio.tracking.Tracker.next_waypoint`, ``gmfloc radio track --map FILE
--policy info``).
"""

from gmfloc.radio.search.grid import Mover, PlanningGrid
from gmfloc.radio.search.policies import (
    POLICIES,
    Decision,
    Policy,
    RobotState,
    available_policies,
    check_policy_names,
    make_policy,
    reading_information,
    register_policy,
)
from gmfloc.radio.search.stop import CHI2_95_2D, FoundRule, region_area

__all__ = [
    "CHI2_95_2D",
    "POLICIES",
    "Decision",
    "FoundRule",
    "Mover",
    "PlanningGrid",
    "Policy",
    "RobotState",
    "available_policies",
    "check_policy_names",
    "make_policy",
    "reading_information",
    "region_area",
    "register_policy",
]
