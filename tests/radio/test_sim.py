"""The building simulator (gmfloc.radio.sim): geometry, propagation, routes, scenarios, maps."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import yaml
from scipy.sparse import lil_matrix
from scipy.sparse.csgraph import dijkstra

from gmfloc.errors import GmflocError
from gmfloc.radio.sim import (
    BUILTIN_SCENARIOS,
    FloorPlan,
    PropagationParams,
    Scenario,
    astar,
    exploration_route,
    load_occupancy_map,
    load_scenario,
    simulate,
    snr_db,
)
from gmfloc.radio.sim.propagation import fading_db, shadowing_along_path

BOX = (-10.0, -10.0, 10.0, 10.0)


def plan(walls, losses) -> FloorPlan:
    return FloorPlan(walls=np.array(walls, float).reshape(-1, 2, 2), wall_loss_db=losses,
                     area=BOX, start_box=BOX, bounds=BOX)


ONE_WALL = plan([[[0, -1], [0, 1]]], [5.0])  # vertical wall on x = 0, |y| <= 1


# ---------------------------------------------------------------------- wall geometry
@pytest.mark.parametrize(
    ("p", "q", "loss"),
    [
        ((-1, 0), (1, 0), 5.0),       # straight through
        ((1, 0.5), (-1, -0.5), 5.0),  # oblique, other direction
        ((-1, 2), (1, 2), 0.0),       # passes above the wall
        ((1, -1), (1, 1), 0.0),       # parallel
        ((0, -2), (0, 2), 0.0),       # collinear, overlapping
        ((-1, 0), (0, 0), 0.0),       # ends on the wall: not behind it
        ((0, 0), (1, 0), 0.0),        # starts on the wall
        ((-1, 1), (1, 1), 0.0),       # through the wall's end point (not owned)
        ((-1, -1), (1, -1), 5.0),     # through the wall's start point (owned)
        ((-1, 0), (-0.5, 0), 0.0),    # stops short
    ],
)
def test_wall_losses_hand_cases(p, q, loss):
    assert ONE_WALL.wall_losses(np.array([p]), np.array([q]))[0] == loss
    assert ONE_WALL.line_of_sight(np.array([p]), np.array([q]))[0] == (loss == 0.0)


def test_two_walls_sum_and_chained_walls_pay_once():
    fp = plan([[[0, -1], [0, 1]], [[2, -1], [2, 1]]], [5.0, 7.0])
    p = np.array([[-1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [3.0, 0.5]])
    q = np.array([[3.0, 0.0], [1.0, 0.0], [3.0, 0.0], [-1.0, -0.5]])
    np.testing.assert_array_equal(fp.wall_losses(p, q), [12.0, 5.0, 7.0, 12.0])
    np.testing.assert_array_equal(fp.line_of_sight(p, q), [False] * 4)
    # A wall split in two at (0, 0) (e.g. a wall and its door): the joint is paid once.
    chained = plan([[[0, -1], [0, 0]], [[0, 0], [0, 1]]], [5.0, 4.0])
    assert chained.wall_losses([-1.0, 0.0], [1.0, 0.0])[0] == 4.0
    assert chained.wall_losses([-1.0, -0.5], [1.0, -0.5])[0] == 5.0


def test_no_walls_and_broadcasting():
    empty = plan(np.zeros((0, 2, 2)), np.zeros(0))
    p = np.random.default_rng(0).uniform(-5, 5, (7, 2))
    np.testing.assert_array_equal(empty.wall_losses(p, [0.0, 0.0]), np.zeros(7))
    assert empty.line_of_sight(p, [0.0, 0.0]).all()
    # (2,) against (K, 2) either way round
    pts = np.array([[-1.0, 0.0], [-1.0, 5.0], [0.5, 0.0]])
    np.testing.assert_array_equal(ONE_WALL.wall_losses([1.0, 0.0], pts), [5.0, 0.0, 0.0])
    np.testing.assert_array_equal(ONE_WALL.wall_losses(pts, [1.0, 0.0]), [5.0, 0.0, 0.0])


def test_crossings_match_a_scalar_reference():
    rng = np.random.default_rng(3)
    walls = rng.uniform(-5, 5, (15, 2, 2))
    fp = plan(walls, rng.uniform(1, 9, 15))
    p, q = rng.uniform(-6, 6, (400, 2)), rng.uniform(-6, 6, (400, 2))

    def crosses(p, q, a, b):
        def orient(o, x, y):
            return np.sign((x[0] - o[0]) * (y[1] - o[1]) - (x[1] - o[1]) * (y[0] - o[0]))
        return (orient(p, q, a) * orient(p, q, b) < 0) and (orient(a, b, p) * orient(a, b, q) < 0)

    ref = np.array([[crosses(p[k], q[k], *walls[w]) for w in range(15)] for k in range(400)])
    np.testing.assert_array_equal(fp.crossings(p, q), ref)
    np.testing.assert_allclose(fp.wall_losses(p, q), ref @ fp.wall_loss_db)


def test_occupancy_blocks_walls_and_outside_area():
    fp = FloorPlan(walls=np.array([[[5.0, 0.0], [5.0, 8.0]]]), wall_loss_db=[5.0],
                   area=(1.0, 1.0, 9.0, 9.0), start_box=(1, 1, 2, 2), bounds=(0, 0, 10, 10))
    grid, origin, h = fp.occupancy(resolution=0.5, clearance=0.3)
    assert grid.shape == (20, 20) and h == 0.5
    np.testing.assert_array_equal(origin, [0.0, 0.0])
    xc = origin[0] + (np.arange(20) + 0.5) * h
    yc = origin[1] + (np.arange(20) + 0.5) * h
    X, Y = np.meshgrid(xc, yc)
    outside = (X < 1) | (X > 9) | (Y < 1) | (Y > 9)
    dist = np.hypot(X - 5.0, np.maximum(0.0, np.maximum(Y - 8.0, -Y)))  # to the wall
    near = dist <= max(0.3, h / math.sqrt(2))
    assert grid[outside].all() and grid[near].all()
    assert not grid[~outside & ~near].any()


# ---------------------------------------------------------------------- propagation
NO_RANDOM = PropagationParams(shadowing_db=0.0, fading=False, noise_floor_db=-100.0)


def test_free_space_equals_log_distance_formula():
    free = plan(np.zeros((0, 2, 2)), np.zeros(0))
    pos = np.column_stack([np.linspace(0.0, 9.0, 50), np.zeros(50)])
    snr, clean, los = snr_db(free, [0.0, 0.0], pos, pos[:, 0], np.random.default_rng(0),
                             NO_RANDOM)
    d = np.maximum(np.abs(pos[:, 0]), 0.5)
    expect = 60.0 - 10 * 2.2 * np.log10(d)
    np.testing.assert_array_equal(clean, expect)
    np.testing.assert_array_equal(snr, np.rint(expect))
    assert los.all()
    # an explicit wall of 7 dB is subtracted exactly
    walled = plan([[[3.0, -1.0], [3.0, 1.0]]], [7.0])
    _, clean_w, los_w = snr_db(walled, [0.0, 0.0], pos, pos[:, 0], np.random.default_rng(0),
                               NO_RANDOM)
    np.testing.assert_array_equal(clean_w, expect - 7.0 * (pos[:, 0] > 3.0))
    np.testing.assert_array_equal(los_w, pos[:, 0] <= 3.0)


def test_rician_los_fading_spreads_less_than_rayleigh_nlos():
    rng = np.random.default_rng(1)
    g_los = fading_db(np.ones(40000, bool), 6.0, rng)
    g_nlos = fading_db(np.zeros(40000, bool), 6.0, rng)
    # E|g|² = 1 for both; dB spread ≈ 5.6 dB (Rayleigh) and ≈ 3.3 dB (K = 6 dB)
    assert abs(np.mean(10 ** (g_los / 10)) - 1) < 0.02
    assert abs(np.mean(10 ** (g_nlos / 10)) - 1) < 0.03
    assert abs(np.std(g_nlos) - 5.57) < 0.15
    assert np.std(g_los) < 0.6 * np.std(g_nlos)
    # Through snr_db: a 0 dB wall makes the path NLOS without changing the mean loss.
    pos = np.column_stack([np.full(20000, 4.0), np.zeros(20000)])
    params = PropagationParams(shadowing_db=0.0, noise_floor_db=-100.0)
    free = plan(np.zeros((0, 2, 2)), np.zeros(0))
    glass = plan([[[2.0, -1.0], [2.0, 1.0]]], [0.0])
    trav = np.arange(20000.0)
    _, c_los, l1 = snr_db(free, [0.0, 0.0], pos, trav, np.random.default_rng(2), params)
    _, c_nlos, l2 = snr_db(glass, [0.0, 0.0], pos, trav, np.random.default_rng(3), params)
    assert l1.all() and not l2.any()
    assert np.std(c_los) < 0.6 * np.std(c_nlos)


def test_wall_lowers_mean_snr_by_its_loss():
    rng = np.random.default_rng(4)
    K = 6000
    pos = np.column_stack([np.full(K, 6.0), np.linspace(-0.5, 0.5, K)])
    trav = np.arange(K, dtype=float)
    params = PropagationParams(fading=False, noise_floor_db=-100.0)
    free = plan(np.zeros((0, 2, 2)), np.zeros(0))
    wall = plan([[[3.0, -2.0], [3.0, 2.0]]], [6.0])
    diffs = [np.mean(snr_db(free, [0.0, 0.0], pos, trav, rng, params)[1])
             - np.mean(snr_db(wall, [0.0, 0.0], pos, trav, rng, params)[1]) for _ in range(4)]
    assert abs(np.mean(diffs) - 6.0) < 1.0


def test_shadowing_is_correlated_over_its_length():
    rng = np.random.default_rng(5)
    s = np.arange(40000) * 0.5            # 0.5 m between samples, L = 3 m → lag 6 samples
    x = shadowing_along_path(s, 4.0, 3.0, rng)
    assert abs(np.std(x) - 4.0) < 0.2 and abs(np.mean(x)) < 0.3
    lag = 6
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert abs(r - math.exp(-1.0)) < 0.04
    r1 = np.corrcoef(x[:-1], x[1:])[0, 1]
    assert abs(r1 - math.exp(-0.5 / 3.0)) < 0.02
    # a standing robot (no distance travelled) sees the same shadowing
    s2 = np.array([0.0, 1.0, 1.0, 1.0, 2.0])
    x2 = shadowing_along_path(s2, 4.0, 3.0, np.random.default_rng(0))
    assert x2[1] == x2[2] == x2[3] and x2[3] != x2[4]
    # long paths (beyond one cumulative-sum block) stay finite and stationary
    far = shadowing_along_path(np.arange(30000.0), 4.0, 3.0, np.random.default_rng(6))
    assert np.all(np.isfinite(far)) and abs(np.std(far[-10000:]) - 4.0) < 0.3


def test_shadowing_matches_the_ar1_recursion():
    """The cumulative-sum evaluation equals the AR(1) recursion with the same normals,
    including stops and blocks longer than the overflow guard."""
    rng = np.random.default_rng(13)
    s = np.cumsum(np.where(rng.random(3000) < 0.1, 0.0, rng.uniform(0.2, 1.5, 3000)))
    s -= s[0]
    x = shadowing_along_path(s, 4.0, 2.0, np.random.default_rng(14))
    e = np.random.default_rng(14).standard_normal(s.size)
    ref = np.empty(s.size)
    ref[0] = 4.0 * e[0]
    for k in range(1, s.size):
        rho = math.exp(-(s[k] - s[k - 1]) / 2.0)
        ref[k] = rho * ref[k - 1] + 4.0 * math.sqrt(1 - rho * rho) * e[k]
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-9)


def test_readings_are_whole_db_and_missing_below_the_floor():
    free = plan(np.zeros((0, 2, 2)), np.zeros(0))
    pos = np.column_stack([np.linspace(1.0, 400.0, 800), np.zeros(800)])
    snr, clean, _ = snr_db(free, [0.0, 0.0], pos, pos[:, 0], np.random.default_rng(7),
                           PropagationParams())
    ok = np.isfinite(snr)
    assert ok.any() and (~ok).any()
    np.testing.assert_array_equal(snr[ok], np.round(snr[ok]))
    assert np.all(snr[ok] >= 3.0)
    np.testing.assert_array_equal(~ok, np.rint(clean) < 3.0)
    np.testing.assert_array_equal(snr[ok], np.rint(clean[ok]))
    assert np.all(np.isfinite(clean))
    with pytest.raises(GmflocError, match="rng"):
        snr_db(free, [0.0, 0.0], pos, pos[:, 0], 7, PropagationParams())  # type: ignore[arg-type]
    with pytest.raises(GmflocError, match="unknown key 'exponant'"):
        snr_db(free, [0.0, 0.0], pos, pos[:, 0], np.random.default_rng(0), {"exponant": 2})


# ---------------------------------------------------------------------- A* and routes
def _dijkstra_cost(grid, start, goal):
    """Reference shortest cost with the same move rules (8-connected, no corner cutting)."""
    ny, nx = grid.shape
    G = lil_matrix((ny * nx, ny * nx))
    for i in range(ny):
        for j in range(nx):
            if grid[i, j]:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    ni, nj = i + di, j + dj
                    if (di or dj) and 0 <= ni < ny and 0 <= nj < nx and not grid[ni, nj]:
                        if di and dj and (grid[i, nj] or grid[ni, j]):
                            continue
                        G[i * nx + j, ni * nx + nj] = math.hypot(di, dj)
    return dijkstra(G.tocsr(), indices=start[0] * nx + start[1])[goal[0] * nx + goal[1]]


def _cost(path):
    return sum(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in itertools.pairwise(path))


def test_astar_avoids_walls_and_is_shortest():
    grid = np.zeros((7, 8), dtype=bool)
    grid[0:5, 3] = True          # wall with a gap at the bottom rows 5–6
    grid[2:7, 5] = True          # wall with a gap at the top rows 0–1
    start, goal = (0, 0), (6, 7)
    path = astar(grid, start, goal)
    assert path[0] == start and path[-1] == goal
    assert not any(grid[c] for c in path)
    for (i, j), (k, m) in itertools.pairwise(path):
        assert max(abs(i - k), abs(j - m)) == 1
        if i != k and j != m:
            assert not grid[i, m] and not grid[k, j]  # no corner cutting
    assert _cost(path) == pytest.approx(_dijkstra_cost(grid, start, goal))
    # open grid: the octile distance
    open_path = astar(np.zeros((6, 9), bool), (0, 0), (5, 8))
    assert _cost(open_path) == pytest.approx(5 * math.sqrt(2) + 3)
    assert astar(grid, (0, 0), (0, 0)) == [(0, 0)]


def test_astar_errors():
    grid = np.zeros((4, 4), dtype=bool)
    grid[:, 2] = True
    with pytest.raises(GmflocError, match="unreachable"):
        astar(grid, (0, 0), (0, 3))
    with pytest.raises(GmflocError, match="blocked"):
        astar(grid, (0, 2), (0, 0))
    with pytest.raises(GmflocError, match="outside"):
        astar(grid, (0, 0), (9, 9))


def test_exploration_route_spacing_and_free_cells():
    sc = load_scenario("nlos")
    fp = sc.floorplan
    start = sc.robots["r1"]
    true = exploration_route(fp, start, np.random.default_rng(8), n_waypoints=5,
                             speed_mps=1.2, rate_hz=2.0, duration_s=200.0)
    assert true.shape == (400, 2)
    np.testing.assert_array_equal(true[0], start)
    step = np.hypot(*np.diff(true, axis=0).T)
    assert np.all(step <= 0.6 * (1 + 1e-9))
    assert np.mean(np.abs(step - 0.6) <= 0.06) > 0.9
    grid, origin, h = fp.occupancy(sc.grid_resolution_m, sc.clearance_m)
    cells = np.floor((true[1:] - origin) / h).astype(int)  # [0] is the given start
    assert not grid[cells[:, 1], cells[:, 0]].any()
    assert np.all(fp.line_of_sight(true[:-1], true[1:]))  # never walks through a wall
    other = exploration_route(fp, start, np.random.default_rng(9), n_waypoints=5,
                              speed_mps=1.2, rate_hz=2.0, duration_s=200.0)
    assert not np.allclose(true, other)


# ---------------------------------------------------------------------- scenarios
def test_simulate_is_reproducible_and_well_formed():
    sc = load_scenario("los")
    a = simulate(sc, np.random.default_rng(11))
    b = simulate(sc, np.random.default_rng(11))
    c = simulate(sc, np.random.default_rng(12))
    K = sc.n_steps()
    for x, y in ((a.log.t, b.log.t), (a.log.xy, b.log.xy), (a.log.snr, b.log.snr),
                 (a.true_xy, b.true_xy), (a.los, b.los), (a.snr_clean, b.snr_clean)):
        np.testing.assert_array_equal(x, y)
    assert list(a.log.robot) == list(b.log.robot)
    assert not np.allclose(a.true_xy, c.true_xy)
    assert len(a.log) == 2 * K and a.true_xy.shape == (2 * K, 2)
    np.testing.assert_array_equal(a.log.t, np.repeat(np.arange(K, dtype=float), 2))
    assert list(a.log.robot[:4]) == ["r1", "r2", "r1", "r2"]
    assert np.all(np.isfinite(a.snr_clean))
    err = a.log.xy - a.true_xy
    assert abs(np.std(err) - sc.pose_noise_m) < 0.01
    assert a.log.meta["sources"] == {"s1": [27.5, 18.0], "s2": [32.5, 22.5]}
    assert a.log.meta["assignment"] == {"r1": "s1", "r2": "s2"}
    assert a.log.meta["seed"] is None and a.log.meta["scenario"]["name"] == "los"
    json.dumps(a.log.meta)  # the side file must be JSON
    # los flags are the geometry between each row's true position and its source
    src = np.array([sc.sources[sc.assignment[r]] for r in a.log.robot])
    np.testing.assert_array_equal(a.los, sc.floorplan.line_of_sight(a.true_xy, src))
    with pytest.raises(GmflocError, match="rng"):
        simulate(sc, 11)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", BUILTIN_SCENARIOS)
def test_builtin_scenarios_los_and_missing_fractions(name):
    sc = load_scenario(name)
    assert sc.name == name and set(sc.robots) == {"r1", "r2"}
    los, missing = {"r1": [], "r2": []}, {"r1": [], "r2": []}
    for seed in range(5):
        res = simulate(sc, np.random.default_rng(seed))
        for r in los:
            sel = res.log.robot == r
            los[r].append(res.los[sel].mean())
            missing[r].append(np.isnan(res.log.snr[sel]).mean())
    for r in los:
        if name == "los":
            assert np.mean(los[r]) >= 0.6, (r, los[r])
        else:
            assert np.mean(los[r]) <= 0.3, (r, los[r])
        assert np.mean(missing[r]) < 0.4, (r, missing[r])


def test_nlos_data_is_not_the_filters_log_linear_model():
    sc = load_scenario("nlos")
    res = simulate(sc, np.random.default_rng(21))
    for r in sc.robots:
        sel = (res.log.robot == r) & np.isfinite(res.log.snr)
        src = np.array(sc.sources[sc.assignment[r]])
        d = np.maximum(np.hypot(*(res.log.xy[sel] - src).T), 0.5)
        A = np.column_stack([np.log10(d), np.ones(d.size)])
        coef, *_ = np.linalg.lstsq(A, res.log.snr[sel], rcond=None)
        resid = res.log.snr[sel] - A @ coef
        assert np.std(resid) > 3.0


def test_scenario_prior_and_round_trip(tmp_path):
    sc = load_scenario("los")
    x0, y0, x1, y1 = sc.floorplan.area
    np.testing.assert_allclose(sc.prior_mean(), [(x0 + x1) / 2, (y0 + y1) / 2])
    np.testing.assert_allclose(sc.prior_cov(), np.diag([((x1 - x0) / 2) ** 2,
                                                        ((y1 - y0) / 2) ** 2]))
    d = sc.to_dict()
    d["name"] = "mine"
    d["prior"] = {"mean": [20.0, 10.0], "cov": [[4.0, 1.0], [1.0, 9.0]]}
    d["duration_s"] = 20
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(d))
    mine = load_scenario(path)
    assert isinstance(mine, Scenario) and mine.name == "mine" and mine.n_steps() == 20
    np.testing.assert_array_equal(mine.floorplan.walls, sc.floorplan.walls)
    np.testing.assert_array_equal(mine.prior_mean(), [20.0, 10.0])
    np.testing.assert_array_equal(mine.prior_cov(), [[4.0, 1.0], [1.0, 9.0]])
    assert mine.propagation == sc.propagation
    jpath = tmp_path / "mine.json"
    jpath.write_text(json.dumps(mine.to_dict()))
    assert load_scenario(str(jpath)).to_dict() == mine.to_dict()


def test_scenario_errors(tmp_path):
    with pytest.raises(GmflocError, match=r"unknown scenario 'x'; built-in: los, nlos, or a path"):
        load_scenario("x")
    with pytest.raises(GmflocError, match="file not found"):
        load_scenario(tmp_path / "nope.json")
    d = load_scenario("los").to_dict()
    cases = [
        ({"speed": 1.0}, "'speed': unknown key"),
        ({"duration_s": -3}, "'duration_s': expected > 0"),
        ({"robots": [{"id": "r1", "start": [1.0]}]}, r"'robots\[0\].start'"),
        ({"assignment": {"r1": "s9", "r2": "s2"}}, r"'assignment.r1'.*s9"),
        ({"propagation": {"exponant": 2.0}}, "unknown key 'exponant'"),
    ]
    for i, (change, msg) in enumerate(cases):
        bad = tmp_path / f"bad{i}.json"
        bad.write_text(json.dumps({**d, **change}))
        with pytest.raises(GmflocError, match=msg) as exc:
            load_scenario(bad)
        assert str(bad) in str(exc.value)
    no_area = {k: v for k, v in d.items() if k != "area"}
    (tmp_path / "noarea.json").write_text(json.dumps(no_area))
    with pytest.raises(GmflocError, match="'area': missing"):
        load_scenario(tmp_path / "noarea.json")


# ---------------------------------------------------------------------- ROS maps
def _write_map(tmp_path, pixels: np.ndarray, *, binary=True, **yaml_over):
    h, w = pixels.shape
    if binary:
        data = b"P5\n# test map\n%d %d\n255\n" % (w, h) + pixels.astype(np.uint8).tobytes()
    else:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
        data = f"P2\n{w} {h}\n255\n{body}\n".encode()
    (tmp_path / "map.pgm").write_bytes(data)
    doc = {"image": "map.pgm", "resolution": 0.5, "origin": [1.0, 2.0, 0.0], "negate": 0,
           "occupied_thresh": 0.65, "free_thresh": 0.196, **yaml_over}
    doc = {k: v for k, v in doc.items() if v is not None}
    (tmp_path / "map.yaml").write_text(yaml.safe_dump(doc))
    return tmp_path / "map.yaml"


def _room_pixels():
    """10 × 8 image (rows top to bottom): free (254) with an occupied (0) 2 × 3 block at
    image rows 2–3, columns 4–6, and an unknown (205) strip on the right."""
    img = np.full((8, 10), 254, dtype=np.uint8)
    img[2:4, 4:7] = 0
    img[:, 9] = 205
    return img


@pytest.mark.parametrize("binary", [True, False])
def test_load_occupancy_map_walls_where_occupied(tmp_path, binary):
    fp = load_occupancy_map(_write_map(tmp_path, _room_pixels(), binary=binary),
                            wall_loss_db=6.0)
    # image rows 2–3 from the top of 8 rows = grid rows 4–5 from the bottom: y ∈ [4, 5) m
    # above origin 2 → y ∈ [4.0, 5.0]; columns 4–6 → x ∈ [1 + 2, 1 + 3.5] = [3.0, 4.5].
    assert fp.bounds == (1.0, 2.0, 6.0, 6.0)
    assert fp.n_walls == 4                      # the block's outline, merged
    xs, ys = fp.walls[..., 0], fp.walls[..., 1]
    assert xs.min() == 3.0 and xs.max() == 4.5 and ys.min() == 4.0 and ys.max() == 5.0
    np.testing.assert_array_equal(fp.wall_loss_db, np.full(4, 3.0))
    # through the block: 6 dB (in + out); beside it: 0; into its middle: one face
    assert fp.wall_losses([2.0, 4.5], [5.5, 4.5])[0] == 6.0
    assert fp.wall_losses([2.0, 3.0], [5.5, 3.0])[0] == 0.0
    assert fp.wall_losses([2.0, 4.5], [3.75, 4.5])[0] == 3.0
    # default area: the free cells' bounding box (the unknown column is excluded)
    assert fp.area == (1.0, 2.0, 5.5, 6.0)
    grid, origin, h = fp.occupancy(0.25, 0.3)
    for xy in ([3.0, 4.5], [4.5, 4.5], [3.75, 4.0], [3.75, 5.0]):  # on the block's faces
        cell = np.floor((np.array(xy) - origin) / h).astype(int)
        assert grid[cell[1], cell[0]]


def test_load_occupancy_map_negate_and_errors(tmp_path):
    inv = 255 - _room_pixels()
    inv[:, 9] = 50  # unknown again after inversion
    fp = load_occupancy_map(_write_map(tmp_path, inv, negate=1))
    assert fp.n_walls == 4 and fp.wall_losses([2.0, 4.5], [5.5, 4.5])[0] == 5.0
    with pytest.raises(GmflocError, match=r"nofile\.yaml: file not found"):
        load_occupancy_map(tmp_path / "nofile.yaml")
    path = _write_map(tmp_path, _room_pixels(), resolution=None)
    with pytest.raises(GmflocError, match=r"map.yaml: missing key 'resolution'"):
        load_occupancy_map(path)
    path = _write_map(tmp_path, _room_pixels())
    (tmp_path / "map.pgm").write_bytes(b"GIF89a....")
    with pytest.raises(GmflocError, match=r"map.pgm: not a PGM image"):
        load_occupancy_map(path)
    (tmp_path / "map.pgm").unlink()
    with pytest.raises(GmflocError, match=r"map image .*map.pgm not found"):
        load_occupancy_map(path)


def test_scenario_with_occupancy_map(tmp_path):
    img = np.full((40, 60), 254, dtype=np.uint8)   # 30 m × 20 m at 0.5 m
    img[[0, -1], :] = 0
    img[:, [0, -1]] = 0
    img[10:40, 30] = 0                             # interior wall, open at the top rows
    _write_map(tmp_path, img, origin=[0.0, 0.0, 0.0])
    d = {
        "name": "mapped", "floorplan": {"map": "map.yaml", "wall_loss_db": 8.0},
        "area": [0.5, 0.5, 29.5, 19.5], "start_box": [1, 1, 3, 3],
        "robots": [{"id": "r1", "start": [2.0, 2.0]}],
        "sources": [{"id": "s1", "xy": [25.0, 5.0]}],
        "assignment": {"r1": "s1"}, "duration_s": 60,
    }
    (tmp_path / "sc.json").write_text(json.dumps(d))
    sc = load_scenario(tmp_path / "sc.json")
    res = simulate(sc, np.random.default_rng(0))
    assert len(res.log) == 60 and np.all(np.isfinite(res.snr_clean))
    assert sc.to_dict()["floorplan"]["map"] == str((tmp_path / "map.yaml").resolve())
    # the interior wall (image column 30 → x ∈ [15, 15.5]) costs 8 dB through both faces
    assert sc.floorplan.wall_losses([10.0, 5.0], [20.0, 5.0])[0] == 8.0


def test_a_receiver_height_gives_3d_distances_and_the_z_column(tmp_path):
    free = plan(np.zeros((0, 2, 2)), np.zeros(0))
    pos = np.column_stack([np.linspace(0.0, 9.0, 50), np.zeros(50)])
    _, clean, _ = snr_db(free, [0.0, 0.0], pos, pos[:, 0], np.random.default_rng(0),
                         NO_RANDOM, height_m=4.0)
    np.testing.assert_allclose(clean, 60.0 - 22.0 * np.log10(np.hypot(pos[:, 0], 4.0)))
    spec = load_scenario("los").to_dict()
    assert "receiver_height_m" not in spec  # the built-in logs are as before
    spec["receiver_height_m"] = 20.0
    sc = Scenario.from_dict(spec, where="drone")
    res = simulate(sc, np.random.default_rng(4))
    assert res.log.z is not None and np.all(res.log.z == 20.0)
    assert res.log.meta["scenario"]["receiver_height_m"] == 20.0
    assert Scenario.from_dict(res.log.meta["scenario"]).receiver_height_m == 20.0
    # 20 m up, no reading is stronger than at 20 m from the source (plus the fading)
    assert np.nanmax(res.log.snr) < 60.0 - 22.0 * np.log10(20.0) + 15.0
    ground = simulate(load_scenario("los"), np.random.default_rng(4))
    assert ground.log.z is None and np.nanmax(ground.log.snr) > np.nanmax(res.log.snr) + 10
    for bad in (-1.0, "high", 1e5):
        with pytest.raises(GmflocError, match="receiver_height_m"):
            Scenario.from_dict({**spec, "receiver_height_m": bad}, where="drone")


def test_ros_map_images_of_16_bits_and_png_read_as_their_8_bit_twins(tmp_path):
    """Map images are read by Pillow: a 16-bit P5 PGM (maxval 1000) and a PNG give the
    walls of the same 8-bit PGM; a truncated image is a one-line error."""
    from PIL import Image

    pix = np.full((12, 16), 254, dtype=np.uint8)
    pix[:, 5] = 0  # a wall
    _write_map(tmp_path, pix)
    ref = load_occupancy_map(tmp_path / "map.yaml")
    h, w = pix.shape
    wide = np.round(pix.astype(float) * 1000 / 255).astype(">u2")
    (tmp_path / "map.pgm").write_bytes(b"P5\n%d %d\n1000\n" % (w, h) + wide.tobytes())
    np.testing.assert_allclose(load_occupancy_map(tmp_path / "map.yaml").walls, ref.walls)
    Image.fromarray(pix).save(tmp_path / "map.png")
    doc = yaml.safe_load((tmp_path / "map.yaml").read_text())
    (tmp_path / "png.yaml").write_text(yaml.safe_dump({**doc, "image": "map.png"}))
    np.testing.assert_allclose(load_occupancy_map(tmp_path / "png.yaml").walls, ref.walls)
    (tmp_path / "map.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + pix.tobytes()[:50])
    with pytest.raises(GmflocError, match=r"map\.pgm: cannot read map image") as info:
        load_occupancy_map(tmp_path / "map.yaml")
    assert "\n" not in str(info.value)


def test_compiled_wall_losses_are_the_table_sums():
    # the compiled sum (kernels on) and the crossing table times the losses: the same
    # numbers to the last bit, for paths in both broadcast directions and through the
    # hand cases' end points
    fp = load_scenario("nlos").floorplan
    rng = np.random.default_rng(5)
    q = np.vstack([rng.uniform(0, 60, (500, 2)) * [1, 40 / 60], fp.walls[:, 0, :]])
    for p in (np.array([20.0, 3.0]), fp.walls[7, 1, :], rng.uniform(0, 40, (q.shape[0], 2))):
        table = fp.crossings(p, q).astype(float) @ fp.wall_loss_db
        np.testing.assert_array_equal(fp.wall_losses(p, q), table)
        np.testing.assert_array_equal(fp.wall_losses(q, p),
                                      fp.crossings(q, p).astype(float) @ fp.wall_loss_db)
