"""The filters' model of a simulated study: the paper's, or the map-aware one (``walls``)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from tests.support import run_cli

from gmfloc.errors import GmflocError
from gmfloc.models.radio import RadioSNR
from gmfloc.models.walls import WithWalls
from gmfloc.radio.sim import load_scenario
from gmfloc.studies.common import study_model
from gmfloc.studies.montecarlo import run_seed
from gmfloc.studies.radio import radio_run, run_radio_bench
from gmfloc.studies.radio_fusion import fusion_run


def test_study_model():
    plan = load_scenario("nlos").floorplan
    m = study_model({"walls": True, "unmapped_prob": 0.1, "R_min": 9.0}, plan, {"q_var": 0.1})
    assert isinstance(m, WithWalls) and m.walls is plan
    assert (m.unmapped_prob, m.params["R_min"], m.q_var) == (0.1, 9.0, 0.1)
    assert type(study_model({}, plan)) is RadioSNR and type(study_model(None, None)) is RadioSNR
    with pytest.raises(GmflocError, match="walls: expected true or false"):
        study_model({"walls": 1}, plan)
    with pytest.raises(GmflocError, match="needs the scenario's floor plan"):
        study_model({"walls": True}, None)
    with pytest.raises(GmflocError, match="unknown parameter"):
        study_model({"unmapped_prob": 0.1}, plan)  # only with walls


def test_the_bench_runs_on_the_map_aware_model():
    # the same simulated run: the map-aware model changes the estimates, the fused and
    # independent modes both take it, and the bound refuses it
    seed = run_seed(4, 0)
    paper = radio_run(0, seed, "nlos", ["pf"], 200, capture=False)
    walls = radio_run(0, seed, "nlos", ["pf"], 200, model_params={"walls": True},
                      capture=False)
    for r in paper["robots"]:
        assert paper["robots"][r]["filters"]["pf"]["final"] != \
            walls["robots"][r]["filters"]["pf"]["final"]
    joint = fusion_run(0, seed, "nlos", ["pf"], 200, model_params={"walls": True})
    assert set(joint["robots"]) == {"s1", "s2"}
    with pytest.raises(GmflocError, match="not --walls"):
        run_radio_bench(["los"], ["pf"], n_particles=20, n_runs=1, model_params={"walls": True},
                        bound=True, progress=False)


def test_bench_command_walls(tmp_path):
    out = tmp_path / "b"
    rc, stdout, err = run_cli(["radio", "bench", "--scenario", "nlos", "--runs", "1",
                               "--particles", "100", "--filters", "pf", "--walls",
                               "--workers", "1", "--out", out, "--json", "--no-progress"])
    assert rc == 0, err
    rep = json.loads(stdout)
    assert rep["config"]["model"]["walls"]["n_walls"] == 98
    rc, _, err = run_cli(["radio", "bench", "--scenario", "los", "--runs", "1", "--particles",
                          "50", "--walls", "--bound", "--out", tmp_path / "c", "--no-progress"])
    assert rc == 2 and "not --walls" in err
    assert np.isfinite(rep["scenarios"]["nlos"]["filters"]["pf"]["mean_error_m"])
