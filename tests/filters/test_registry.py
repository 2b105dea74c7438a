"""The registry: option declarations, OptionError, FILTER.KEY=VALUE parsing, the
deterministic-filter shim and the options table of docs/filters.md."""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import numpy as np
import pytest
from scipy.special import chdtri

import gmfloc
from gmfloc.errors import GmflocError, OptionError
from gmfloc.filters import (
    GMF,
    EKFOptions,
    GMFOptions,
    PFOptions,
    PGMDUOptions,
    UKFOptions,
    available_filters,
    check_setup,
    filter_options,
    is_deterministic,
    make_filter,
    options_table,
    options_type,
    parse_option,
    parse_options,
    register,
    resolve_options,
    validate_options,
)
from gmfloc.filters.base import Filter
from gmfloc.filters.options import Scheme
from gmfloc.models import LinearGaussian
from gmfloc.numerics.resampling import SCHEMES
from oracles import F2, H2, MU0, P0, Q2, R2, estimates_over

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def model():
    return LinearGaussian(F2, Q2, H2, R2)


# --- declarations ---------------------------------------------------------------------
def test_filter_options_are_the_declared_defaults():
    assert filter_options("ekf") == {}
    assert filter_options("ukf") == {"alpha": 1.0, "beta": 2.0, "kappa": 0.0}
    assert filter_options("pf") == {"ess_threshold": 0.5, "scheme": "systematic",
                                    "roughen": 0.0}
    assert filter_options("gmf") == {
        "init_cov": "identity", "mean_noise": True, "mi_bound": "replace", "weight_cov": "R",
        "resample": "always", "scheme": "systematic", "ess_threshold": 0.5,
        "bandwidth": None, "mi_bound_order": "physical", "branches": "dominant",
        "iterations": 1, "mi_excess": "drop", "reduce": None}
    shared = {"eps": 5.0, "min_pts": 8, "merge_threshold": None, "weight_cov": "R",
              "refine": None, "scheme": "systematic", "dbscan_method": "auto",
              "noise": "drop"}
    assert filter_options("pgm-ds") == {**shared, "innovation": "consistent"}
    assert filter_options("pgm-du") == {**shared, "alpha": 0.01, "beta": 2.0, "kappa": 0.0}
    for name in available_filters():
        assert options_type(name).filter_name == name
        assert options_type(name)().as_dict() == filter_options(name)


def test_scheme_literal_is_the_registered_schemes():
    assert set(typing.get_args(Scheme)) == set(SCHEMES)


def test_a_filter_keeps_its_checked_options(model):
    filt = make_filter("gmf", model, n_particles=50, rng=0, mi_bound="project",
                       ess_threshold=1, bandwidth=np.float64(0.3))
    assert isinstance(filt.options, GMFOptions)
    assert filt.options.mi_bound == "project"
    assert filt.options.ess_threshold == 1.0 and type(filt.options.ess_threshold) is float
    assert filt.h == 0.3 and type(filt.h) is float
    assert make_filter("gmf", model, n_particles=32, rng=0).h == 32 ** -0.2
    pgm = make_filter("pgm-ds", model, n_particles=50, rng=0, min_pts=np.int64(4))
    assert pgm.options.min_pts == 4 and type(pgm.options.min_pts) is int
    assert pgm.merge_threshold == float(chdtri(2, 0.95))  # the default: χ²⁻¹(0.05, n)
    assert make_filter("pgm-ds", model, n_particles=50, rng=0,
                       merge_threshold=3).merge_threshold == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        filt.options.mi_bound = "off"  # type: ignore[misc]


@pytest.mark.parametrize(("name", "kw", "label"), [
    ("gmf", {"mi_bound": "clip"}, "gmf.mi_bound"),
    ("gmf", {"mean_noise": "yes"}, "gmf.mean_noise"),
    ("gmf", {"mean_noise": 1}, "gmf.mean_noise"),
    ("gmf", {"resample": "never"}, "gmf.resample"),
    ("gmf", {"scheme": "magic"}, "gmf.scheme"),
    ("gmf", {"ess_threshold": 0.0}, "gmf.ess_threshold"),
    ("gmf", {"ess_threshold": float("nan")}, "gmf.ess_threshold"),
    ("gmf", {"bandwidth": 0.0}, "gmf.bandwidth"),
    ("gmf", {"bandwidth": -1.0}, "gmf.bandwidth"),
    ("gmf", {"bandwidth": "wide"}, "gmf.bandwidth"),
    ("gmf", {"bandwidth": 1e200}, "gmf.bandwidth"),
    ("gmf", {"bandwidth": 10.5}, "gmf.bandwidth"),
    ("pf", {"ess_threshold": 1.5}, "pf.ess_threshold"),
    ("pf", {"ess_threshold": True}, "pf.ess_threshold"),
    ("pgm-ds", {"eps": 0.0}, "pgm-ds.eps"),
    ("pgm-ds", {"min_pts": 0}, "pgm-ds.min_pts"),
    ("pgm-ds", {"min_pts": 4.0}, "pgm-ds.min_pts"),
    ("pgm-ds", {"merge_threshold": -0.5}, "pgm-ds.merge_threshold"),
    ("pgm-ds", {"innovation": "noisy"}, "pgm-ds.innovation"),
    ("pgm-du", {"refine": "gmm"}, "pgm-du.refine"),
    ("pgm-du", {"dbscan_method": "fast"}, "pgm-du.dbscan_method"),
    ("pgm-du", {"alpha": 0.0}, "alpha"),
    ("ukf", {"alpha": float("inf")}, "alpha"),
    ("ukf", {"kappa": float("nan")}, "kappa"),
])
def test_a_bad_value_is_an_option_error_naming_the_option(name, kw, label, model):
    with pytest.raises(OptionError, match=re.escape(label)) as info:
        make_filter(name, model, n_particles=50, rng=0, **kw)
    assert isinstance(info.value, GmflocError) and isinstance(info.value, ValueError)
    (value,) = kw.values()
    assert repr(value) in str(info.value) or repr(float(value)) in str(info.value)
    with pytest.raises(OptionError, match=re.escape(label)):
        validate_options(name, kw)


def test_the_message_says_what_is_allowed():
    with pytest.raises(OptionError) as info:
        GMFOptions(mi_bound="clip")
    assert str(info.value) == (
        "gmf.mi_bound: expected one of \"replace\", \"project\", \"off\", got 'clip'")
    with pytest.raises(OptionError) as info:
        PFOptions(ess_threshold=2)
    assert str(info.value) == "pf.ess_threshold: expected a number in (0, 1], got 2"
    with pytest.raises(OptionError, match=r"a number in \(0, 10\] or None, got 0"):
        GMFOptions(bandwidth=0)


@pytest.mark.parametrize("name", ["ekf", "gmf", "pf", "pgm-ds", "pgm-du", "ukf"])
def test_an_unknown_option_is_an_option_error_listing_the_valid_ones(name, model):
    with pytest.raises(OptionError, match=r"unknown option\(s\) \['bogus'\]") as info:
        make_filter(name, model, n_particles=50, rng=0, bogus=1)
    msg = str(info.value)
    assert msg.startswith(f"{name}: ")
    for opt in filter_options(name):
        assert repr(opt) in msg
    if name == "ekf":
        assert "ekf has no options" in msg


def test_unknown_filter_is_an_option_error(model):
    for call in (lambda: make_filter("gmm", model), lambda: filter_options("gmm"),
                 lambda: is_deterministic("gmm"), lambda: validate_options("gmm", {})):
        with pytest.raises(OptionError, match=r"unknown filter 'gmm'.*'gmf'"):
            call()


def test_class_constructor_validates_like_make_filter(model):
    with pytest.raises(OptionError, match=r"gmf\.resample"):
        GMF(model, 50, 0, resample="sometimes")
    assert GMF(model, 50, 0, resample=None).options.resample is None


def test_register_needs_an_own_options_declaration():
    with pytest.raises(TypeError, match="Options"):
        @register("no-options")
        class _NoOptions(Filter):
            pass
    assert "no-options" not in available_filters()
    assert UKFOptions is not PGMDUOptions and EKFOptions().as_dict() == {}


# --- deterministic filters --------------------------------------------------------------
def test_which_filters_are_deterministic():
    assert {n: is_deterministic(n) for n in available_filters()} == {
        "ekf": True, "ukf": True, "gmf": False, "pf": False, "pgm-ds": False,
        "pgm-du": False}


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_deterministic_filters_accept_and_ignore_n_and_rng(name, linear2d):
    model, zs, _, _ = linear2d
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    a = make_filter(name, model, n_particles=3000, rng=rng)
    b = make_filter(name, model)
    c = make_filter(name, model, n_particles=7, rng=11)
    assert (a.N, b.N, c.N) == (1, 1, 1) and a.rng is None and c.rng is None
    ra, rb, rc = (estimates_over(f, zs, 10) for f in (a, b, c))
    for (ma, ca), (mb, cb), (mc, cc) in zip(ra, rb, rc, strict=True):
        assert np.array_equal(ma, mb) and np.array_equal(ca, cb)
        assert np.array_equal(ma, mc) and np.array_equal(ca, cc)
    assert rng.bit_generator.state == state  # never drawn from
    with pytest.raises(GmflocError, match="n_particles"):
        make_filter(name, model, n_particles=0)
    with pytest.raises(GmflocError, match="rng"):
        make_filter(name, model, rng="seed")


def test_stochastic_filters_still_need_n_and_rng(model):
    with pytest.raises(GmflocError, match="n_particles"):
        make_filter("pf", model, n_particles=1, rng=0)
    with pytest.raises(GmflocError, match="rng"):
        make_filter("pf", model, n_particles=10)


def test_validate_setup_builds_deterministic_filters_with_any_n(model):
    assert check_setup(["ekf", "ukf"], 1, None, {}, model) == {"ekf": {}, "ukf": {}}
    with pytest.raises(GmflocError, match="particles: pf needs at least 2"):
        check_setup(["ekf", "pf"], 1, None, {}, model)


# --- studies.common goes through the registry ----------------------------------------
def test_resolve_options_checks_names_and_values_and_keeps_values_as_given():
    defaults = {"pgm-ds": {"eps": 1, "min_pts": 4}}
    out = resolve_options(["gmf", "pgm-ds"], {"gmf": {"mi_bound": "off"}}, defaults)
    assert out == {"gmf": {"mi_bound": "off"}, "pgm-ds": {"eps": 1, "min_pts": 4}}
    assert type(out["pgm-ds"]["eps"]) is int
    with pytest.raises(GmflocError, match=r"^option: gmf: unknown option\(s\) \['bogus'\]"):
        resolve_options(["gmf"], {"gmf": {"bogus": 1}}, {})
    with pytest.raises(GmflocError, match=r"^option: gmf\.mi_bound: expected one of"):
        resolve_options(["gmf"], {"gmf": {"mi_bound": "sideways"}}, {})
    with pytest.raises(GmflocError, match=r"^option: filter 'pf' is not among"):
        resolve_options(["gmf"], {"pf": {}}, {})
    with pytest.raises(GmflocError, match=r"^filters: unknown filter 'nope'"):
        resolve_options(["nope"], None, {})


# --- FILTER.KEY=VALUE -----------------------------------------------------------------------
@pytest.mark.parametrize(("spec", "expected"), [
    ("gmf.mi_bound=project", ("gmf", "mi_bound", "project")),
    ("gmf.weight_cov=S", ("gmf", "weight_cov", "S")),
    ('gmf.weight_cov="S"', ("gmf", "weight_cov", "S")),
    ("gmf.resample=null", ("gmf", "resample", None)),
    ("gmf.resample=None", ("gmf", "resample", None)),
    ("gmf.mean_noise=false", ("gmf", "mean_noise", False)),
    ("gmf.mean_noise=True", ("gmf", "mean_noise", True)),
    ("gmf.mean_noise=FALSE", ("gmf", "mean_noise", False)),
    ("gmf.bandwidth=0.25", ("gmf", "bandwidth", 0.25)),
    ("gmf.bandwidth=1e-1", ("gmf", "bandwidth", 0.1)),
    ("pf.ess_threshold=1", ("pf", "ess_threshold", 1)),
    ("pgm-ds.min_pts=4", ("pgm-ds", "min_pts", 4)),
    ("pgm-du.refine=kmeans", ("pgm-du", "refine", "kmeans")),
    (" gmf . mi_bound =off", ("gmf", "mi_bound", "off")),
])
def test_parse_option_types_the_value(spec, expected):
    got = parse_option(spec)
    assert got == expected
    assert type(got[2]) is type(expected[2])


def test_bare_key_is_for_the_default_filter():
    assert parse_option("mi_bound=project", default_filter="gmf") == (
        "gmf", "mi_bound", "project")
    assert parse_option("pf.scheme=residual", default_filter="gmf") == (
        "pf", "scheme", "residual")
    with pytest.raises(OptionError, match=r"'mi_bound=project': expected FILTER\.KEY=VALUE$"):
        parse_option("mi_bound=project")
    with pytest.raises(OptionError, match="pf has no option 'mi_bound'"):
        parse_option("mi_bound=project", default_filter="pf")


@pytest.mark.parametrize(("spec", "needle"), [
    ("gmf.mi_bound", "expected FILTER.KEY=VALUE"),
    ("gmfmi_bound=project", "expected FILTER.KEY=VALUE"),
    ("=1", "expected FILTER.KEY=VALUE"),
    (".mi_bound=off", "expected FILTER.KEY=VALUE"),
    ("gmf.=off", "expected FILTER.KEY=VALUE"),
    ("nope.mi_bound=off", "unknown filter 'nope'"),
    ("gmf.bogus=1", "gmf has no option 'bogus'; valid: ['bandwidth'"),
    ("ekf.alpha=1", "ekf has no options"),
    ("gmf.mi_bound=sideways", "gmf.mi_bound: expected one of"),
    ("gmf.weight_cov=1", "gmf.weight_cov: expected one of \"R\", \"S\", got 1"),
    ("gmf.mean_noise=yes", "gmf.mean_noise: expected one of True, False, got 'yes'"),
    ("pf.ess_threshold=2", "pf.ess_threshold: expected a number in (0, 1], got 2"),
    ("pgm-ds.min_pts=4.5", "pgm-ds.min_pts: expected an integer >= 1, got 4.5"),
])
def test_malformed_or_bad_specs_are_option_errors_naming_the_spec(spec, needle):
    with pytest.raises(OptionError) as info:
        parse_option(spec)
    assert needle in str(info.value)
    assert repr(spec) in str(info.value) or "unknown filter" in needle


def test_parse_options_groups_by_filter_and_later_items_win():
    items = ["gmf.mi_bound=project", "pf.ess_threshold=0.5", "resample=ess",
             "gmf.mi_bound=off", "pgm-ds.eps=1.0"]
    assert parse_options(items, default_filter="gmf") == {
        "gmf": {"mi_bound": "off", "resample": "ess"},
        "pf": {"ess_threshold": 0.5},
        "pgm-ds": {"eps": 1.0},
    }
    assert parse_options([]) == {}
    with pytest.raises(OptionError, match="resample=ess"):
        parse_options(items)
    parsed = parse_options(["gmf.resample=null", "gmf.mean_noise=false"])
    filt = gmfloc.make_filter("gmf", LinearGaussian(F2, Q2, H2, R2), n_particles=20, rng=0,
                              **parsed["gmf"])
    assert filt.options.resample is None and filt.options.mean_noise is False
    filt.initialize(MU0, P0)


# --- the docs table -----------------------------------------------------------------------
def test_docs_options_table_is_the_generated_one():
    text = (ROOT / "docs" / "filters.md").read_text()
    section = text.split("\n## Options\n", 1)[1].split("\n## ", 1)[0]
    table = "\n".join(ln for ln in section.splitlines() if ln.startswith("|")) + "\n"
    assert table == options_table()
    rows = options_table().splitlines()[2:]
    assert len(rows) == sum(max(len(filter_options(n)), 1) for n in available_filters())
    assert '| `gmf` | `mi_bound` | `"replace"` | one of "replace", "project", "off" |' in (
        options_table())


def test_repr_names_the_filter_its_model_size_step_and_changed_options():
    import gmfloc
    from gmfloc.models import LinearGaussian

    model = LinearGaussian(F=np.eye(2), Q=np.eye(2), H=np.eye(2), R=np.eye(2))
    f = gmfloc.make_filter("gmf", model, n_particles=10, rng=0, mi_bound="off")
    assert repr(f) == "GMF(model=LinearGaussian(n=2), n_particles=10, k=None, " \
                      "options={'mi_bound': 'off'})"
    f.initialize(np.zeros(2), np.eye(2))
    f.predict(1)
    assert repr(f) == "GMF(model=LinearGaussian(n=2), n_particles=10, k=1, " \
                      "options={'mi_bound': 'off'})"
    assert repr(gmfloc.make_filter("ekf", model)) == "EKF(model=LinearGaussian(n=2), k=None)"
