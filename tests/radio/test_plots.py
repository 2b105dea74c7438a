"""Figures of radio-source localisation: files written, content drawn, input checked.

The beliefs are synthetic rings (the shape a range-only SNR measurement gives),
built directly as :class:`Mixture` objects: no filter is run.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import AxesImage, imread

from gmfloc.errors import GmflocError
from gmfloc.filters.base import Mixture
from gmfloc.numerics.gaussian import mixture_log_pdf
from gmfloc.radio import plots as rp

PNG = b"\x89PNG\r\n\x1a\n"
WALLS = np.array([
    [[-20, -20], [20, -20]], [[20, -20], [20, 20]], [[20, 20], [-20, 20]],
    [[-20, 20], [-20, -20]], [[0, -20], [0, -5]],
], dtype=float)
FILTERS = ("gmf", "pf", "pgm-ds", "pgm-du")


def ring(N: int, radius: float = 10.0, centre=(0.0, 0.0), var: float | None = 0.3,
         seed: int = 0) -> Mixture:
    """``N`` equally weighted components (``var`` None: particles) on a circle."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.0, 2.0 * np.pi, N)
    means = np.column_stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th)])
    covs = None if var is None else np.tile(var * np.eye(2), (N, 1, 1))
    return Mixture(np.full(N, -np.log(N)), means, covs)


def assert_png(path):
    assert path.is_file() and path.stat().st_size > 0
    assert path.read_bytes()[:8] == PNG
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert not list(path.parent.glob(".*.tmp")), "temporary file left behind"


def labels(ax):
    return ax.get_title(), ax.get_xlabel(), ax.get_ylabel()


# --- helpers ----------------------------------------------------------------------------
def test_filter_colors_are_fixed_and_fallback_is_stable():
    assert set(FILTERS) | {"ekf", "ukf"} <= set(rp.FILTER_COLORS)
    assert len(set(rp.FILTER_COLORS.values())) == len(rp.FILTER_COLORS)
    assert rp.filter_color("gmf") == rp.FILTER_COLORS["gmf"]
    assert rp.filter_color("my-filter") == rp.filter_color("my-filter")
    assert rp.filter_color("my-filter") in rp.FALLBACK_COLORS


def test_cov_ellipse_of_diag_4_1_has_semi_axes_4_and_2():
    pts = rp.cov_ellipse([1.0, -2.0], np.diag([4.0, 1.0]), nsig=2)
    r = np.linalg.norm(pts - [1.0, -2.0], axis=1)
    assert r.max() == pytest.approx(4.0) and r.min() == pytest.approx(2.0)
    np.testing.assert_allclose(pts[0], pts[-1])  # closed polygon


def test_cov_ellipse_lies_on_the_mahalanobis_contour():
    cov = np.array([[3.0, 1.2], [1.2, 2.0]])
    pts = rp.cov_ellipse([0.0, 0.0], cov, nsig=3, n=50)
    d2 = np.einsum("ij,jk,ik->i", pts, np.linalg.inv(cov), pts)
    np.testing.assert_allclose(d2, 9.0)


def test_cov_ellipse_degenerate_and_bad_covariances():
    flat = rp.cov_ellipse([0, 0], [[1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(flat[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(rp.cov_ellipse([1, 1], np.zeros((2, 2))), 1.0)
    with pytest.raises(GmflocError, match="cov"):
        rp.cov_ellipse([0, 0], [[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(GmflocError, match="mean"):
        rp.cov_ellipse([0, 0, 0], np.eye(2))


def test_density_of_a_ring_is_higher_on_the_ring_than_at_its_centre():
    X, Y, D = rp.density_grid(ring(2000, var=0.3), (-15, -15, 15, 15), 60)
    assert X.shape == Y.shape == D.shape == (60, 60)
    r = np.hypot(X, Y)
    on_ring, centre = D[np.abs(r - 10.0) < 0.5].mean(), D[r < 3.0].max()
    assert on_ring > 1e3 * centre
    cell = (30.0 / 60) ** 2
    assert D.sum() * cell == pytest.approx(1.0, abs=0.01)  # the ring lies inside the box


def test_density_grid_agrees_with_mixture_log_pdf():
    rng = np.random.default_rng(3)
    N = 300
    A = rng.normal(size=(N, 2, 2))
    covs = A @ np.swapaxes(A, 1, 2) + 0.05 * np.eye(2)
    log_w = np.log(rng.dirichlet(np.ones(N)))
    mix = Mixture(log_w, rng.normal(scale=4.0, size=(N, 2)), covs)
    X, Y, D = rp.density_grid(mix, (-10, -8, 10, 8), 24, cutoff_nsig=None)
    ref = np.exp(mixture_log_pdf(np.column_stack([X.ravel(), Y.ravel()]), log_w, mix.means,
                                 covs)).reshape(D.shape)
    np.testing.assert_allclose(D, ref, rtol=1e-10)
    _, _, D_pruned = rp.density_grid(mix, (-10, -8, 10, 8), 24)
    peak = np.sum(np.exp(log_w) / (2 * np.pi * np.sqrt(np.linalg.det(covs))))
    assert np.max(np.abs(D_pruned - ref)) <= np.exp(-12.5) * peak


def test_density_grid_projects_a_3d_mixture_on_xy():
    mix3 = Mixture(np.zeros(1), np.array([[1.0, 2.0, 5.0]]), np.diag([1.0, 4.0, 9.0])[None])
    mix2 = Mixture(np.zeros(1), np.array([[1.0, 2.0]]), np.diag([1.0, 4.0])[None])
    np.testing.assert_allclose(rp.density_grid(mix3, (-3, -3, 5, 7), 10)[2],
                               rp.density_grid(mix2, (-3, -3, 5, 7), 10)[2])


def test_density_grid_rejects_particles_and_bad_boxes():
    with pytest.raises(GmflocError, match="mixture"):
        rp.density_grid(ring(50, var=None), (-1, -1, 1, 1))
    with pytest.raises(GmflocError, match="box"):
        rp.density_grid(ring(50), (1, -1, -1, 1))
    with pytest.raises(GmflocError, match=r"mixture\.log_w"):
        rp.density_grid(Mixture(np.zeros(3), np.zeros((2, 2)), np.tile(np.eye(2), (2, 1, 1))),
                        (-1, -1, 1, 1))


# --- figures across runs and the environment --------------------------------------------
def environment_inputs():
    t = np.linspace(0.0, 1.0, 30)[:, None]
    tracks = {1: np.hstack([-15 + 25 * t, -15 + 27 * t]), 2: np.hstack([-15 + 30 * t, -12 + 0 * t])}
    sources = {1: (3.0, 2.0), 2: (-12.0, 12.0)}
    estimates = {1: {"gmf": (4.0, 3.0), "pf": (1.0, 1.0), "pgm-ds": (5.0, 0.0)},
                 2: {"gmf": (-10.0, 10.0), "pf": (-13.0, 14.0)}}
    return tracks, sources, estimates


def test_plot_environment(tmp_path):
    tracks, sources, estimates = environment_inputs()
    kw = {"area": (-18, -18, 18, 18), "start_box": (-17, -17, -12, -12), "title": "Env"}
    fig = rp.draw_environment(WALLS, tracks, sources, estimates, **kw)
    (ax,) = fig.axes
    assert labels(ax) == ("Env", "x (m)", "y (m)")
    assert ax.get_aspect() == 1.0
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    for entry in ("allowed area", "start box", "walls", "robot 1 track", "gmf estimate",
                  "pf estimate", "true source"):
        assert entry in legend
    assert legend.count("gmf estimate") == 1  # one entry per filter, not per robot
    gmf_marker = next(line for line in ax.lines if line.get_label() == "gmf estimate")
    assert gmf_marker.get_color() == rp.FILTER_COLORS["gmf"]
    out = rp.plot_environment(WALLS, tracks, sources, estimates, tmp_path / "env.png", **kw)
    assert out == tmp_path / "env.png"
    assert_png(out)


def test_plot_environment_rejects_bad_input(tmp_path):
    tracks, sources, estimates = environment_inputs()
    with pytest.raises(GmflocError, match="tracks"):
        rp.plot_environment(WALLS, {}, sources, estimates, tmp_path / "x.png")
    with pytest.raises(GmflocError, match=r"tracks\[1\]"):
        rp.plot_environment(WALLS, {1: np.zeros((5, 4))}, sources, estimates, tmp_path / "x.png")
    with pytest.raises(GmflocError, match=r"sources\[2\]"):
        rp.plot_environment(WALLS, tracks, {1: (0, 0), 2: (1, 2, 3, 4)}, {}, tmp_path / "x.png")
    with pytest.raises(GmflocError, match="walls"):
        rp.plot_environment(np.zeros((3, 2)), tracks, sources, estimates, tmp_path / "x.png")
    with pytest.raises(GmflocError, match="estimates"):
        rp.plot_environment(WALLS, tracks, {1: (0, 0)}, estimates, tmp_path / "x.png")
    with pytest.raises(GmflocError, match="start_box"):
        rp.plot_environment(WALLS, tracks, sources, {}, tmp_path / "x.png",
                            start_box=(0, 0, -1, 1))
    assert not list(tmp_path.iterdir())


def test_plot_error_vs_time_pads_runs_of_different_lengths(tmp_path):
    rng = np.random.default_rng(1)
    errors = {"gmf": rng.gamma(2.0, 5.0, (10, 40)),
              "pf": [np.full(20, 3.0), np.full(40, 5.0)]}
    fig = rp.draw_error_vs_time(errors, dt=0.5, title="Err")
    (ax,) = fig.axes
    assert labels(ax) == ("Err", "time t (s)", "position error ‖ŝ − s‖ (m)")
    pf = next(line for line in ax.lines if line.get_label().startswith("pf"))
    t, y = pf.get_data()
    assert t[-1] == pytest.approx(0.5 * 39)
    np.testing.assert_allclose(y[:20], 4.0)
    np.testing.assert_allclose(y[20:], 5.0)  # only the long run is left
    assert pf.get_color() == rp.FILTER_COLORS["pf"]
    assert_png(rp.plot_error_vs_time(errors, tmp_path / "err.png", dt=0.5))
    with pytest.raises(GmflocError, match="errors"):
        rp.plot_error_vs_time({}, tmp_path / "x.png")
    with pytest.raises(GmflocError, match=r"errors\['gmf'\]"):
        rp.plot_error_vs_time({"gmf": np.zeros((2, 3, 4))}, tmp_path / "x.png")
    with pytest.raises(GmflocError, match="dt"):
        rp.plot_error_vs_time(errors, tmp_path / "x.png", dt=0.0)


def test_plot_violins(tmp_path):
    rng = np.random.default_rng(2)
    values = {"gmf": rng.gamma(2, 5, 30), "pf": rng.gamma(3, 5, 30), "ekf": [7.0],
              "pgm-ds": np.r_[rng.gamma(2, 6, 20), np.nan]}
    fig = rp.draw_violins(values, ylabel="average position error (m)", title="Errors")
    (ax,) = fig.axes
    assert labels(ax) == ("Errors", "filter", "average position error (m)")
    assert [t.get_text() for t in ax.get_xticklabels()] == list(values)
    assert len(ax.get_legend().get_texts()) == 4
    assert_png(rp.plot_violins(values, tmp_path / "v.png", ylabel="error (m)", title="E"))
    times = {"gmf": rng.normal(220, 20, 30), "pf": rng.normal(80, 5, 30),
             "pgm-ds": np.r_[rng.normal(800, 50, 30), 0.0]}
    fig = rp.draw_violins(times, ylabel="iteration time (ms)", title="Times", log=True)
    ticks = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert "100" in ticks
    assert_png(rp.plot_violins(times, tmp_path / "t.png", ylabel="time (ms)", title="T",
                               log=True))
    with pytest.raises(GmflocError, match="values"):
        rp.plot_violins({}, tmp_path / "x.png", ylabel="y", title="t")
    with pytest.raises(GmflocError, match=r"values\['pf'\]"):
        rp.plot_violins({"pf": [np.nan]}, tmp_path / "x.png", ylabel="y", title="t")
    with pytest.raises(GmflocError, match=r"values\['pf'\]"):
        rp.plot_violins({"pf": np.ones((3, 2))}, tmp_path / "x.png", ylabel="y", title="t")


def scatter_points(rng):
    def cloud(R, err, ms, sd_ms=None):
        sd = 0.1 * ms if sd_ms is None else sd_ms
        return np.column_stack([rng.normal(err, 2.0, R), rng.normal(ms, sd, R)])

    return {
        "los": {"gmf": cloud(15, 19, 220), "pf": cloud(15, 21, 80), "pgm-ds": cloud(15, 19, 800),
                "pgm-du": np.array([22.0, 710.0])},  # a single run: no ellipse
        "nlos": {"gmf": cloud(15, 17, 220), "pf": cloud(15, 27, 80),
                 "ekf": cloud(5, 30, 0.5, sd_ms=0.0)},  # constant time: a flat ellipse
    }


def test_plot_error_time_scatter(tmp_path):
    points = scatter_points(np.random.default_rng(4))
    fig = rp.draw_error_time_scatter(points, title="Trade-off")
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == ["los", "nlos", "averaged over scenarios"]
    assert "Trade-off" in fig.get_suptitle()
    assert axes[0].get_ylabel() == "average iteration time (ms)"
    assert all(ax.get_xlabel() == "average position error (m)" for ax in axes)
    assert axes[0].get_yscale() == "log"  # 0.5 ms to 800 ms
    legend = [t.get_text() for t in axes[2].get_legend().get_texts()]
    assert "gmf (30 runs)" in legend and "pgm-du (1 run)" in legend
    lin = rp.draw_error_time_scatter({"one": {"gmf": points["los"]["gmf"]}})
    assert len(lin.axes) == 1 and lin.axes[0].get_yscale() == "linear"
    assert_png(rp.plot_error_time_scatter(points, tmp_path / "s.png"))
    with pytest.raises(GmflocError, match="points"):
        rp.plot_error_time_scatter({}, tmp_path / "x.png")
    with pytest.raises(GmflocError, match=r"points\['los'\]"):
        rp.plot_error_time_scatter({"los": {}}, tmp_path / "x.png")
    with pytest.raises(GmflocError, match=r"points\['los'\]\['gmf'\]"):
        rp.plot_error_time_scatter({"los": {"gmf": np.ones((4, 3))}}, tmp_path / "x.png")


# --- beliefs -----------------------------------------------------------------------------
def snapshots():
    out = []
    for k, t in enumerate((10.0, 60.0)):
        r = 10.0 - 4.0 * k
        track = np.column_stack([np.linspace(-15, -10 + 5 * k, 10), np.full(10, -10.0)])
        out.append({
            "time": t, "robot_xy": track[-1], "track": track, "source": (0.0, 0.0),
            "beliefs": {
                "pf": ring(5000, r, var=None, seed=k),
                "pgm-ds": ring(20, r, var=2.0, seed=k),
                "gmf": ring(2000, r, var=0.3, seed=k),
            },
        })
    out[1]["beliefs"]["ekf"] = Mixture(np.zeros(1), np.zeros((1, 2)), 4.0 * np.eye(2)[None])
    return out


def test_plot_belief_snapshots_shows_the_ring(tmp_path):
    fig = rp.draw_belief_snapshots(snapshots(), walls=WALLS, title="Beliefs", grid_n=60)
    assert fig.get_suptitle() == "Beliefs"
    main = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    axes = np.array(main).reshape(2, 4)  # rows: times, columns: pf, pgm-ds, gmf, ekf
    densities = [a for a in main if any(isinstance(c, AxesImage) for c in a.get_children())]
    assert len(bars) == len(densities) >= 1  # every density has its colour bar
    assert all(b.get_ylabel() == "density (1/m²)" for b in bars)
    assert axes[0, 0].get_title().startswith("pf, t = 10 s")
    assert axes[1, 0].get_xlabel() == "x (m)" and axes[1, 0].get_ylabel() == "y (m)"
    assert all(ax.get_xlim() == axes[0, 0].get_xlim() for ax in axes.ravel())  # one view box
    assert "no belief" in [t.get_text() for t in axes[0, 3].texts]
    particles = [c for c in axes[0, 0].collections if len(c.get_offsets()) > 100]
    assert len(particles) == 1 and len(particles[0].get_offsets()) == rp.MAX_PARTICLES
    (image,) = [a for a in axes[0, 2].get_children() if isinstance(a, AxesImage)]
    D = np.asarray(image.get_array())
    x0, x1, y0, y1 = image.get_extent()
    xs = np.linspace(x0, x1, D.shape[1])
    ys = np.linspace(y0, y1, D.shape[0])
    r = np.hypot(*np.meshgrid(xs, ys))
    assert D[np.abs(r - 10.0) < 0.5].mean() > 1e3 * D[r < 3.0].max()  # the ring, not a blob
    assert not [a for a in axes[0, 1].get_children() if isinstance(a, AxesImage)]  # ellipses
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "true source" in legend and "robot" in legend
    out = rp.plot_belief_snapshots(snapshots(), tmp_path / "b.png", walls=WALLS, grid_n=60)
    assert_png(out)


def test_plot_belief_snapshots_view_box_without_walls(tmp_path):
    snaps = snapshots()[:1]
    fig = rp.draw_belief_snapshots(snaps, grid_n=40)
    x0, x1 = fig.axes[0].get_xlim()
    assert -18 < x0 < -15 and 10 < x1 < 13  # the track (from x = -15), the ring (r = 10), margin
    assert_png(rp.plot_belief_snapshots(snaps, tmp_path / "b.png", box=(-12, -12, 12, 12),
                                        grid_n=40))


def test_plot_belief_snapshots_rejects_bad_input(tmp_path):
    with pytest.raises(GmflocError, match="snapshots"):
        rp.plot_belief_snapshots([], tmp_path / "x.png")
    snap = snapshots()[0]
    del snap["source"]
    with pytest.raises(GmflocError, match=r"snapshots\[0\]: missing key\(s\) \['source'\]"):
        rp.plot_belief_snapshots([snap], tmp_path / "x.png")
    snap = snapshots()[0]
    snap["beliefs"]["gmf"] = Mixture(np.zeros(3), np.zeros((3, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(GmflocError, match=r"snapshots\[0\]\['beliefs'\]\['gmf'\]\.covs"):
        rp.plot_belief_snapshots([snap], tmp_path / "x.png")


def frames(n: int, N: int = 300):
    out = []
    for k in range(n):
        track = np.column_stack([np.linspace(-15, -15 + k, k + 1), np.full(k + 1, -10.0)])
        out.append({"time": float(k), "robot_xy": track[-1], "track": track,
                    "source": (0.0, 0.0), "belief": ring(N, 10.0 - 0.2 * k, var=0.5, seed=k)})
    return out


def test_animate_belief_writes_a_gif(tmp_path):
    from PIL import Image

    out = rp.animate_belief(frames(12), tmp_path / "a.gif", walls=WALLS, fps=5, grid_n=30,
                            max_frames=6)
    assert out == tmp_path / "a.gif"
    assert out.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    with Image.open(out) as im:
        assert im.n_frames == 6
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left
    particles = [{**f, "belief": Mixture(f["belief"].log_w, f["belief"].means)}
                 for f in frames(3)]
    assert rp.animate_belief(particles, tmp_path / "p.gif", max_frames=3).stat().st_size > 0


def test_animate_belief_caps_the_frames_at_60():
    fig, anim, count = rp.build_animation(frames(70, N=5))
    assert count == 60
    assert fig.axes[0].get_xlabel() == "x (m)" and fig.axes[0].get_ylabel() == "y (m)"
    anim._init_draw()  # (a private call: avoids the "deleted without rendering" warning)


def test_animate_belief_rejects_bad_input(tmp_path):
    with pytest.raises(GmflocError, match="frames"):
        rp.animate_belief([], tmp_path / "x.gif")
    with pytest.raises(GmflocError, match=r"frames\[0\]\['belief'\]"):
        rp.animate_belief([{**frames(1)[0], "belief": "ring"}], tmp_path / "x.gif")
    with pytest.raises(GmflocError, match="fps"):
        rp.animate_belief(frames(2), tmp_path / "x.gif", fps=0)
    assert not list(tmp_path.iterdir())


def test_violins_of_few_values_are_boxes_not_densities():
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Rectangle

    rng = np.random.default_rng(3)
    fig = rp.draw_violins({"gmf": rng.gamma(2, 5, 40), "pf": [3.0, 4.0, 6.0, 9.0]},
                          ylabel="error (m)", title="E")
    (ax,) = fig.axes
    bodies = [c for c in ax.collections if isinstance(c, PolyCollection)]
    boxes = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(bodies) == 1  # gmf's density only: pf has n = 4 < MIN_VIOLIN
    (box,) = boxes
    assert box.get_y() == pytest.approx(np.percentile([3, 4, 6, 9], 25))
    assert box.get_height() == pytest.approx(np.subtract(*np.percentile([3, 4, 6, 9], [75, 25])))
    assert "fewer than 10 values" in ax.get_legend().get_title().get_text()


def test_scatter_ellipse_stays_at_positive_errors_and_the_title_fits():
    rng = np.random.default_rng(4)
    spread = np.column_stack([rng.gamma(0.8, 6.0, 40), rng.normal(5.0, 0.5, 40)])
    fig = rp.draw_error_time_scatter({"nlos": {"gmf": spread}})
    ax = fig.axes[0]
    for line in ax.get_lines():
        if len(line.get_xdata()) > 100:  # the ellipse
            assert np.min(line.get_xdata()) > 0.0
    fig.canvas.draw()
    title = fig._suptitle.get_window_extent()
    assert title.x0 >= 0 and title.x1 <= fig.bbox.width  # not clipped


def test_draw_functions_draw_into_a_given_axes():
    from gmfloc.figures import new_figure
    from gmfloc.studies.tricyclist_plots import draw_rmse

    fig = new_figure(8, 3)
    a, b, c = fig.subplots(1, 3)
    assert rp.draw_error_vs_time({"gmf": np.ones((2, 5))}, ax=a) is fig
    assert rp.draw_violins({"pf": [1.0, 2.0]}, ylabel="y", title="t", ax=b) is fig
    assert draw_rmse({"gmf": [1.0, 0.5], "pf": [2.0, 1.0]}, ax=c) is fig
    assert len(fig.axes) == 3 and a.get_lines() and c.get_lines()
    # one colour per filter, whatever the order of the filters
    assert c.get_lines()[0].get_color() == rp.filter_color("gmf")
    assert c.get_lines()[1].get_color() == rp.filter_color("pf")
