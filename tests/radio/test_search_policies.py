"""The search layer: planning grid, stop rule, the information objective, the policies."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from gmfloc.errors import GmflocError, OptionError
from gmfloc.filters import Mixture
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.search import (
    CHI2_95_2D,
    FoundRule,
    Mover,
    PlanningGrid,
    RobotState,
    available_policies,
    make_policy,
    reading_information,
    region_area,
)
from gmfloc.radio.search.online import WaypointPlanner, load_map
from gmfloc.radio.sim import astar, load_scenario


@pytest.fixture(scope="module")
def los():
    return load_scenario("los")


@pytest.fixture(scope="module")
def grid(los):
    return PlanningGrid(los.floorplan, los.grid_resolution_m, los.clearance_m)


def _cloud(center, sd, N=3000, seed=0):
    rng = np.random.default_rng(seed)
    means = rng.normal(center, sd, size=(N, 2))
    return Mixture(np.full(N, -math.log(N)), means, np.tile(0.04 * np.eye(2), (N, 1, 1)))


def test_registry_names_and_bad_input(grid):
    assert available_policies() == ["explore", "greedy", "info"]
    rng = np.random.default_rng(0)
    with pytest.raises(OptionError, match="unknown policy 'nope'"):
        make_policy("nope", grid, RadioSNR(), rng)
    with pytest.raises(OptionError, match="unknown option 'horizon'"):
        make_policy("info", grid, RadioSNR(), rng, horizon=3)
    with pytest.raises(OptionError, match="n_points: expected a positive number"):
        make_policy("info", grid, RadioSNR(), rng, n_points=-1)
    with pytest.raises(GmflocError, match="rng"):
        make_policy("info", grid, RadioSNR(), 1)


def test_geodesic_distances_are_the_a_star_path_lengths(grid):
    start = grid.cell_of((29.0, 3.0))
    dist, pred = grid.distances(start)
    goals = [grid.cell_of(p, reachable_from=start) for p in ((27.5, 18.0), (40.0, 30.0),
                                                              (16.0, 10.0))]
    for goal in goals:
        cells = np.array(astar(grid.blocked, start, goal), float)
        length = np.sum(np.hypot(*np.diff(cells, axis=0).T)) * grid.h
        assert dist[grid.flat(goal)] == pytest.approx(length, abs=1e-9)
    paths = grid.tree_paths(pred, grid.flat(start), [grid.flat(g) for g in goals])
    for row, goal in zip(paths, goals, strict=True):
        cells = [grid.unflat(k) for k in row if k >= 0]
        assert cells[-1] == goal
        steps = np.abs(np.diff(np.array([start, *cells]), axis=0))
        assert steps.max() == 1 and not grid.blocked[tuple(np.array(cells).T)].any()


def test_cell_of_snaps_to_the_nearest_free_cell(grid):
    i, j = grid.cell_of((27.0, 0.0))  # on the outer wall: blocked
    assert not grid.blocked[i, j]
    assert np.hypot(*(grid.centres([(i, j)])[0] - (27.0, 0.0))) < 1.5


def test_mover_advances_by_arc_length():
    m = Mover((0.0, 0.0))
    m.follow([[0, 0], [3, 0], [3, 4]])
    assert m.advance(2.0) == pytest.approx([2.0, 0.0])
    assert m.advance(2.0) == pytest.approx([3.0, 1.0])
    assert m.advance(10.0) == pytest.approx([3.0, 4.0])
    assert m.done and m.travelled_m == pytest.approx(7.0)


def test_region_area_and_the_hold():
    assert CHI2_95_2D == pytest.approx(5.991464547)
    assert region_area(np.diag([0.5, 2.0])) == pytest.approx(math.pi * CHI2_95_2D * 1.0)
    rule = FoundRule(found_area=4.0, hold_s=10.0)
    small, big = 0.01 * np.eye(2), 10.0 * np.eye(2)
    assert not rule.update(0.0, small)
    assert not rule.update(5.0, big)       # restarts the clock
    assert not rule.update(6.0, small)
    assert not rule.update(15.0, small)
    assert rule.update(16.0, small) and rule.found_at == 16.0
    assert rule.update(17.0, big)          # found stays found
    with pytest.raises(GmflocError, match="found_area"):
        FoundRule(found_area=0.0)


def test_reading_information_bounds():
    M = 50
    assert reading_information(np.zeros((M, M))) == pytest.approx(0.0, abs=1e-12)
    far = np.full((M, M), 1e6)
    np.fill_diagonal(far, 0.0)
    assert reading_information(far) == pytest.approx(math.log(M))
    # two groups of points 4σ apart: about one bit (log 2) of information
    x = np.r_[np.zeros(M // 2), np.full(M // 2, 40.0)]
    sq = (x[:, None] - x[None, :]) ** 2
    assert reading_information(sq) == pytest.approx(math.log(2), rel=0.01)


def test_info_goes_where_the_readings_separate_the_hypotheses(grid):
    """Two equally likely source positions east and west of the robot, the same distance
    away: standing still cannot tell them apart; ``info`` drives toward one of them
    (readings grow on one side), and its expected gain is positive."""
    rng = np.random.default_rng(3)
    a, b = np.array([22.0, 18.0]), np.array([38.0, 18.0])
    pts = np.vstack([rng.normal(a, 0.3, (1500, 2)), rng.normal(b, 0.3, (1500, 2))])
    bel = Mixture(np.full(3000, -math.log(3000)), pts, None)
    robot = RobotState("r1", (30.0, 18.0), "s")
    dec = make_policy("info", grid, RadioSNR(), np.random.default_rng(1)).decide(
        {"s": bel}, [robot])["r1"]
    assert dec.gain_nats > 0.2 and dec.score > 0
    assert abs(dec.goal[0] - 30.0) > 4.0  # it moves along the axis that separates a and b
    assert np.hypot(*(dec.path[0] - robot.xy)) < 1e-9
    assert np.hypot(*(dec.path[-1] - dec.goal)) < 1e-9


def test_sequential_greedy_spreads_robots_that_share_a_belief(grid):
    """Every lattice cell is a candidate (no random draw), so the two calls score the same
    paths: with r1's planned readings counted, r2's best score can only drop, and r2 goes
    elsewhere than r1."""
    bel = _cloud((30.0, 20.0), 6.0)
    model = RadioSNR()
    r1, r2 = RobotState("r1", (29.0, 12.0), "s"), RobotState("r2", (31.0, 12.0), "s")

    def policy():
        return make_policy("info", grid, model, np.random.default_rng(1), n_candidates=10_000)

    solo = policy().decide({"s": bel}, [r2])["r2"]
    both = policy().decide({"s": bel}, [r1, r2])
    assert both["r2"].score < solo.score
    assert np.hypot(*(both["r1"].goal - both["r2"].goal)) > 3.0
    # with separate beliefs each robot decides alone: r2 as if r1 were not there (up to
    # the subsampling of the belief to M points, drawn afresh per belief)
    sep = policy().decide({"a": bel, "b": bel}, [RobotState("r1", (29.0, 12.0), "a"),
                                                 RobotState("r2", (31.0, 12.0), "b")])
    assert sep["r2"].score == pytest.approx(solo.score, rel=0.15)


def test_greedy_and_explore(grid):
    bel = _cloud((27.5, 18.0), 0.5)
    g = make_policy("greedy", grid, RadioSNR(), np.random.default_rng(0)).decide(
        {"s": bel}, [RobotState("r1", (29.0, 3.0), "s")])["r1"]
    assert np.hypot(*(g.goal - bel.moments()[0])) < 0.5
    # explore is belief-blind: the same tour whatever the belief
    goals = []
    for b in (bel, _cloud((40.0, 30.0), 3.0)):
        pol = make_policy("explore", grid, RadioSNR(), np.random.default_rng(7))
        goals.append(pol.decide({"s": b}, [RobotState("r1", (29.0, 3.0), "s")])["r1"].goal)
    assert np.array_equal(goals[0], goals[1])


def test_info_is_reproducible(grid):
    bel = _cloud((30.0, 20.0), 5.0)
    out = [make_policy("info", grid, RadioSNR(), np.random.default_rng(5)).decide(
        {"s": bel}, [RobotState("r1", (29.0, 8.0), "s")])["r1"].goal for _ in range(2)]
    assert np.array_equal(*out)


def test_waypoint_planner_loads_maps(los, tmp_path):
    assert load_map(los).shape == (80, 120)
    pgm = tmp_path / "m.pgm"
    img = np.full((20, 30), 254, np.uint8)
    img[:, 15] = 0  # a wall with a gap
    img[8:11, 15] = 254
    pgm.write_bytes(b"P5\n30 20\n255\n" + img.tobytes())
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n")
    wp = WaypointPlanner(tmp_path / "m.yaml", "greedy")
    dec = wp.next(_cloud((12.0, 5.0), 0.3, N=100), (2.0, 5.0), RadioSNR())
    assert dec.goal[0] > 8.0 and wp.last is dec
    with pytest.raises(GmflocError, match="map"):
        load_map(3.0)


@pytest.mark.slow
def test_one_info_decision_is_fast(grid):
    """The budget is 50 ms at N = 3000 on one core (measured in docs/results/search.md);
    here only a loose bound that a loaded test machine keeps."""
    from threadpoolctl import threadpool_limits

    bel = _cloud((30.0, 20.0), 6.0)
    pol = make_policy("info", grid, RadioSNR(), np.random.default_rng(0))
    robot = [RobotState("r1", (29.0, 8.0), "s")]
    with threadpool_limits(1):
        pol.decide({"s": bel}, robot)
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            pol.decide({"s": bel}, robot)
            ts.append(time.perf_counter() - t0)
    assert min(ts) < 0.25


def test_information_objective_reads_the_walls(los):
    # the map-aware model's predicted readings at a cell: the mapped line minus the walls
    # between the cell and each point, mixed with the unmapped line (not the walls between
    # the origin and the offsets, as a translation of the paper's lines would give)
    from gmfloc.models.walls import WithWalls
    from gmfloc.radio.search.policies import _moment_matched

    m = WithWalls(los.floorplan, unmapped_prob=0.05)
    points = np.random.default_rng(2).uniform([10, 5], [50, 35], (64, 2))
    where = np.array([[29.0, 3.0], [20.0, 18.0]])
    mu, sd = _moment_matched(m, points, where, 3.0)
    for q, cell in enumerate(where):
        mapped, unmapped = m.branches(points, 0, cell)
        want = np.maximum(0.95 * mapped.zhat[:, 0] + 0.05 * unmapped.zhat[:, 0], 3.0)
        np.testing.assert_allclose(mu[q], want, rtol=1e-12)
    assert np.all(sd > 0)
    paper, _ = _moment_matched(m.paper, points, where, 3.0)
    assert np.any(paper - mu > 5.0)  # some points are behind walls from the cells


def test_information_counts_readings_as_the_filter_will(los, grid):
    # a robot whose filter has read the places around it many times: the readings it would
    # take there are worth little (the tempering), so the same paths gain less; without a
    # tempering every reading counts as a new one
    from gmfloc.radio.tempering import Tempering

    bel = _cloud((30.0, 15.0), 3.0)
    here = (30.0, 8.0)
    temp = Tempering()
    for k in range(400):  # 400 s of driving to and fro within 6 m of here
        temp.scale(float(k), [30.0 + 6.0 * math.sin(k / 7.0), 8.0 + 1.5 * math.cos(k / 5.0)],
                   range_m=8.0)
    fresh = make_policy("info", grid, RadioSNR(), np.random.default_rng(0))
    worn = make_policy("info", grid, RadioSNR(), np.random.default_rng(0))
    plain = make_policy("info", grid, RadioSNR(), np.random.default_rng(0))
    a = fresh.decide({"s": bel}, [RobotState("r", here, "s", Tempering())])["r"]
    b = worn.decide({"s": bel}, [RobotState("r", here, "s", temp)])["r"]
    c = plain.decide({"s": bel}, [RobotState("r", here, "s")])["r"]
    assert b.gain_nats < 0.8 * a.gain_nats and a.gain_nats <= c.gain_nats
