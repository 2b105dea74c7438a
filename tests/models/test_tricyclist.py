"""The blind tricyclist model (SPEC §2): Jacobians, Taylor branch, schedule, simulation."""

from __future__ import annotations

import numpy as np
import pytest

import gmfloc
from gmfloc.models.tricyclist import (
    B_W,
    COMMANDS,
    DT,
    ETA_TAYLOR,
    N_STEPS,
    P0,
    Q_DIAG,
    SIGMAS,
    X0,
    Tricyclist,
    _closed_terms,
    _taylor_terms,
    sinc_terms,
)

MODEL = Tricyclist()
# steps whose command is in the initial speed ramp (γ = 0), cruising, turning right,
# reversing while steering left, and the final ramp down
STEPS = [1, 5, 21, 40, 70, 76, 90, 96, 97, 98, 99, 120, 164, 166, 216, 240, 270, 282]


def random_states(rng, N=6):
    """States spread around the trajectory, with angles anywhere."""
    x = np.empty((N, 7))
    x[:, :2] = rng.uniform(-40, 40, (N, 2))
    x[:, 2:5] = rng.uniform(-np.pi, np.pi, (N, 3))
    x[:, 5:] = rng.normal(0, 0.15, (N, 2))
    return x


def fd_jacobian(fun, x, eps):
    """Central differences of ``fun: (N, a) -> (N, b)``, returning ``(N, b, a)``."""
    cols = []
    for j in range(x.shape[1]):
        d = np.zeros(x.shape[1])
        d[j] = eps
        cols.append((fun(x + d) - fun(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


def eta_of(k, w1=0.0, w2=0.0):
    V, g = COMMANDS[k - 1]
    return DT * (V + w1) * np.tan(g + w2) / B_W


def assert_jac_close(J, J_fd, rtol=1e-6, atol=1e-8):
    scale = np.maximum(np.abs(J_fd), 1.0)
    err = np.abs(J - J_fd) / scale
    assert np.all(err < rtol + atol), f"max scaled error {err.max():.3g}"


# --- command table and constants --------------------------------------------------
def test_constants_and_commands():
    assert COMMANDS.shape == (N_STEPS, 2) and N_STEPS == 282 and DT == 0.5
    assert X0.shape == (7,) and P0.shape == (7, 7)
    assert np.allclose(np.diag(P0)[:3], [18.75**2, 18.75**2, (5 * np.pi / 8) ** 2])
    assert np.allclose(MODEL.Q(1), np.diag(Q_DIAG))
    V, g = COMMANDS.T
    assert V[20] == pytest.approx(1.8) and V[0] == 0.0
    assert V[65] == pytest.approx(1.755) and V[74] == pytest.approx(0.945)
    assert np.all(g[75:95] == -0.21480044750582214)
    assert np.all(V[98:163] == -0.45) and np.all(g[95:165] == 0.12951931887297355)
    assert V[281] == pytest.approx(0.0, abs=1e-12)
    assert not COMMANDS.flags.writeable


# --- Jacobians ---------------------------------------------------------------------
@pytest.mark.parametrize("k", STEPS)
def test_F_matches_finite_differences(k):
    x = random_states(np.random.default_rng(k))
    J_fd = fd_jacobian(lambda y: MODEL.f(y, k), x, 1e-6)
    assert MODEL.F(x, k).shape == (6, 7, 7)
    assert_jac_close(MODEL.F(x, k), J_fd)


@pytest.mark.parametrize("k", STEPS)
def test_Gamma_matches_finite_differences(k):
    x = random_states(np.random.default_rng(100 + k))
    J_fd = fd_jacobian(lambda w: MODEL.f(x, k, w), np.zeros((len(x), 5)), 1e-6)
    G = MODEL.Gamma(x, k)
    assert G.shape == (len(x), 7, 5)
    assert_jac_close(G, J_fd)


def test_jacobian_steps_cover_both_eta_branches():
    etas = np.abs([eta_of(k) for k in STEPS])
    assert np.any(etas == 0.0)  # γ = 0 (or V = 0): Taylor branch at η = 0
    assert np.any((etas > 0) & (etas <= ETA_TAYLOR))  # slow reversing: small η ≠ 0
    assert np.any((etas > ETA_TAYLOR) & (etas < 1.5 * ETA_TAYLOR))  # just above
    assert np.any(etas > 3 * ETA_TAYLOR)  # turning right at 0.9 m/s


def test_sinc_derivatives_match_finite_differences():
    eta = np.array([-0.5, -0.021, -0.0199, -0.01, -1e-4, 0.0, 1e-3, 0.0195, 0.0205, 0.3, 1.2])
    eps = 1e-7
    s, c, ds, dc = sinc_terms(eta)
    sp, cp, _, _ = sinc_terms(eta + eps)
    sm, cm, _, _ = sinc_terms(eta - eps)
    assert np.allclose(ds, (sp - sm) / (2 * eps), rtol=1e-6, atol=1e-8)
    assert np.allclose(dc, (cp - cm) / (2 * eps), rtol=1e-6, atol=1e-8)
    assert np.allclose(s, np.sinc(eta / np.pi), rtol=1e-14, atol=0)
    nz = np.abs(eta) >= 0.01  # the textbook form cancels badly nearer 0
    assert np.allclose(c[nz], (np.cos(eta[nz]) - 1) / eta[nz], rtol=1e-9, atol=0)


@pytest.mark.parametrize("k", [1, 4, 7, 10, 277, 280])
def test_H_matches_finite_differences(k):
    x = random_states(np.random.default_rng(200 + k), N=8)
    H = MODEL.H(x, k)
    assert H.shape == (8, 1, 7)

    def h_local(y):  # differences through the wrapped residual: no jump at ±π
        return MODEL.residual(MODEL.h(y, k), MODEL.h(x, k))

    assert_jac_close(H, fd_jacobian(h_local, x, 1e-6))


# --- Taylor branch --------------------------------------------------------------------
@pytest.mark.parametrize("eta", [ETA_TAYLOR, -ETA_TAYLOR, 0.5 * ETA_TAYLOR, 1.5 * ETA_TAYLOR])
def test_taylor_and_closed_forms_agree(eta):
    t = _taylor_terms(np.array(eta))
    c = _closed_terms(np.array(eta))
    for a, b in zip(t, c, strict=True):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-14)


def test_sinc_terms_limits():
    s, c, ds, dc = sinc_terms(np.array([0.0, 1.0]))
    assert s[0] == 1.0 and c[0] == 0.0 and ds[0] == 0.0 and dc[0] == -0.5
    assert s[1] == pytest.approx(np.sin(1.0)) and c[1] == pytest.approx(np.cos(1.0) - 1)


def test_f_continuous_across_taylor_threshold():
    k = 80  # steering right
    V, g = COMMANDS[k - 1]
    x = random_states(np.random.default_rng(3), N=4)
    out = []
    for factor in (1 - 1e-13, 1 + 1e-13):
        eta = -ETA_TAYLOR * factor  # γ < 0: η < 0
        w1 = eta * B_W / (DT * np.tan(g)) - V
        w = np.tile([w1, 0, 0, 0, 0], (len(x), 1))
        out.append(MODEL.f(x, k, w))
        assert (abs(eta_of(k, w1)) <= ETA_TAYLOR) == (factor < 1)
    assert np.allclose(out[0], out[1], rtol=1e-12, atol=0)


# --- simulation -------------------------------------------------------------------
def test_noise_free_simulation_is_deterministic_and_hand_computable():
    states, zs = MODEL.simulate(np.random.default_rng(0), noise=False)
    states2, _ = MODEL.simulate(np.random.default_rng(99), noise=False)
    assert states.shape == (N_STEPS + 1, 7) and len(zs) == N_STEPS + 1
    assert np.array_equal(states, states2)
    assert np.array_equal(states[0], X0)
    k = np.arange(N_STEPS + 1)
    # merry-go-rounds: constant rates, angles advance φ̇ Δ per step
    assert np.all(states[:, 5:] == X0[5:])
    assert np.allclose(states[:, 3:5], X0[3:5] + np.outer(k, X0[5:]) * DT, rtol=0, atol=1e-12)
    # γ = 0 over the intervals k = 0..74: heading stays π/2, the rider moves only north
    assert np.all(states[:76, 2] == np.pi / 2)
    assert np.allclose(states[:76, 0], X0[0], rtol=0, atol=1e-12)
    dY = np.cumsum(COMMANDS[:75, 0] * DT)
    assert np.allclose(states[1:76, 1], X0[1] + dY, rtol=0, atol=1e-12)
    assert states[75, 1] - X0[1] == pytest.approx(DT * COMMANDS[:75, 0].sum())
    # the scripted route of SPEC §2 brings the rider back to the origin, heading west
    assert np.allclose(states[-1, :2], 0.0, atol=1e-6)
    assert np.cos(states[-1, 2]) == pytest.approx(-1.0, abs=1e-9)


def test_noise_free_measurements_equal_h_and_are_wrapped():
    states, zs = MODEL.simulate(np.random.default_rng(0), noise=False)
    for k in range(N_STEPS + 1):
        ch = MODEL.channels(k)
        if ch.size == 0:
            assert zs[k] is None
            continue
        assert zs[k].shape == (1,)
        assert np.array_equal(zs[k], MODEL.h(states[k : k + 1], k)[0])
    _, noisy = MODEL.simulate(np.random.default_rng(5))
    z_all = np.concatenate([z for z in noisy + zs if z is not None])
    assert np.all((z_all > -np.pi) & (z_all <= np.pi))


def test_noisy_simulation_is_reproducible():
    a = MODEL.simulate(np.random.default_rng(42))
    b = MODEL.simulate(np.random.default_rng(42))
    c = MODEL.simulate(np.random.default_rng(43))
    assert np.array_equal(a[0], b[0])
    assert all((x is None and y is None) or np.array_equal(x, y)
               for x, y in zip(a[1], b[1], strict=True))
    assert not np.array_equal(a[0], c[0])
    m1 = MODEL.initial_mean(np.random.default_rng(1))
    assert np.array_equal(m1, MODEL.initial_mean(np.random.default_rng(1)))
    assert m1.shape == (7,)


# --- measurement schedule and wrapping ------------------------------------------------
def test_channel_schedule():
    sched = {k: MODEL.channels(k) for k in range(0, N_STEPS + 5)}
    ch0 = [k for k, c in sched.items() if c.tolist() == [0]]
    ch1 = [k for k, c in sched.items() if c.tolist() == [1]]
    assert len(ch0) == 47 and ch0[0] == 1 and ch0[-1] == 277
    assert len(ch1) == 47 and ch1[0] == 4 and ch1[-1] == 280
    assert ch0 == list(range(1, 278, 6)) and ch1 == list(range(4, 281, 6))
    assert all(sched[k].size == 0 for k in sched if k not in ch0 + ch1)
    assert sched[0].size == 0 and sched[0].dtype.kind == "i"
    x = X0[None]
    assert MODEL.h(x, 2).shape == (1, 0) and MODEL.H(x, 2).shape == (1, 0, 7)
    assert MODEL.R(2, np.zeros(0)).shape == (0, 0)
    assert MODEL.R(1, np.zeros(1)) == pytest.approx(SIGMAS[0] ** 2)
    assert MODEL.R(4, np.zeros(1)) == pytest.approx(SIGMAS[1] ** 2)


def test_h_geometry_by_hand():
    # rider at the origin facing east, friend 1 at φ1 = 0: (7.5, −15) minus (0.3, 0)
    x = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    assert MODEL.h(x, 1)[0, 0] == pytest.approx(np.arctan2(-15.0, 7.2))
    # friend 2 at φ2 = π/2: (2, 21.5); facing north, the bearing is measured from north
    x = np.array([[2.0, 0.0, np.pi / 2, 0.0, np.pi / 2, 0.0, 0.0]])
    assert MODEL.h(x, 4)[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_residual_wraps_and_broadcasts():
    assert MODEL.residual(np.pi - 0.01, -np.pi + 0.01) == pytest.approx(-0.02)
    assert MODEL.residual(-np.pi + 0.01, np.pi - 0.01) == pytest.approx(0.02)
    z = np.array([3.1])
    zhat = np.array([[-3.1], [0.0], [3.0]])
    r = MODEL.residual(z, zhat)
    assert r.shape == (3, 1)
    assert r[:, 0] == pytest.approx([6.2 - 2 * np.pi, 3.1, 0.1])
    a = np.zeros((4, 3, 1)) + 3.0
    b = np.full((4, 1, 1), -3.0)
    assert MODEL.residual(a, b).shape == (4, 3, 1)
    assert np.allclose(MODEL.residual(a, b), 6.0 - 2 * np.pi)
    ll = MODEL.log_likelihood(np.array([0.1]), X0[None].repeat(3, 0), 1)
    assert ll.shape == (3,) and np.all(np.isfinite(ll))


# --- bad input --------------------------------------------------------------------------
def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="x"):
        MODEL.f(np.zeros((3, 6)), 1)
    with pytest.raises(ValueError, match="x"):
        MODEL.F(np.zeros(7), 1)
    with pytest.raises(ValueError, match="x"):
        MODEL.h(np.zeros((2, 6)), 1)
    with pytest.raises(gmfloc.ShapeError, match="w"):
        MODEL.f(np.zeros((3, 7)), 1, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="w"):
        MODEL.f(np.zeros((3, 7)), 1, np.zeros((2, 5)))
    with pytest.raises(ValueError, match="k"):
        MODEL.f(np.zeros((3, 7)), 0)
    with pytest.raises(ValueError, match="k"):
        MODEL.F(np.zeros((3, 7)), N_STEPS + 1)


# --- with a filter ------------------------------------------------------------------------
def test_ekf_runs_over_the_whole_scenario():
    _, zs = MODEL.simulate(np.random.default_rng(0), noise=False)
    filt = gmfloc.make_filter("ekf", MODEL)
    filt.initialize(X0, P0)
    for k in range(1, N_STEPS + 1):
        filt.predict(k)
        filt.update(k, zs[k])
        mean, cov = filt.estimate()
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
    assert mean.shape == (7,) and cov.shape == (7, 7)
