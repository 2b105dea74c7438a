"""The stress suite: each variant's data is what it claims, and a --quick run reports
every variant and method with the documented keys."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gmfloc.cli.common import Parser
from gmfloc.cli.radio_stress import add_stress_action
from gmfloc.errors import GmflocError
from gmfloc.models.radio import RadioSNR
from gmfloc.radio.logs import Track
from gmfloc.studies.stress import (
    JUNK_RANGE,
    VARIANTS,
    early_fade,
    junk_readings,
    power_offset,
    resample_with_pauses,
    run_stress,
    sim_variant,
    split_method,
    steeper_slope,
    write_z_log,
)

METHOD_KEYS = {"final_error_m", "mean_error_m", "coverage95", "mean_nees"}


def _track(K: int = 100, dt: float = 1.0) -> Track:
    rng = np.random.default_rng(0)
    snr = rng.integers(10, 50, K).astype(float)
    snr[3] = np.nan
    return Track("r1", np.arange(K) * dt, np.column_stack([np.arange(K), np.zeros(K)]) * 1.0,
                 snr, np.array([5.0, 5.0]))


def test_resampled_to_10hz_with_two_60s_pauses():
    tr = _track()
    out = resample_with_pauses(tr)
    assert len(out) == 10 * 100 + 2 * 600  # 10× the rows and two 60 s pauses at 10 Hz
    dt = np.diff(out.t)
    assert np.allclose(dt, 0.1) and out.t[-1] == pytest.approx(99.9 + 120)
    assert np.isfinite(out.snr).sum() == 10 * 99 + 1200  # held readings; NaN row stays NaN
    # a pause: 600 rows standing at one place, the last reading repeated
    still = np.flatnonzero(np.all(np.diff(out.xy, axis=0) == 0, axis=1))
    assert len(still) >= 2 * 600 - 2
    assert len(resample_with_pauses(_track(dt=0.5))) == 5 * 100 + 2 * 600  # 2 Hz → 10 Hz
    assert len(resample_with_pauses(_track(dt=4.0), pause_s=6.0)) == 40 * 100 + 2 * 60


def test_fade_junk_power_and_slope_change_what_they_claim():
    tr = _track()
    faded = early_fade(tr)
    diff = np.nan_to_num(faded.snr - tr.snr)
    assert np.flatnonzero(diff).tolist() == [5] and diff[5] == -30.0  # 5th reading (row 3 NaN)
    junk = junk_readings(tr, np.random.default_rng(1))
    changed = np.isfinite(tr.snr) & (junk.snr != tr.snr)
    assert changed.sum() == round(0.05 * 99) == 5
    assert np.all((junk.snr[changed] >= JUNK_RANGE[0]) & (junk.snr[changed] <= JUNK_RANGE[1]))
    assert np.array_equal(np.isnan(junk.snr), np.isnan(tr.snr))
    assert np.allclose(np.nan_to_num(power_offset(tr).snr - tr.snr), np.where(
        np.isfinite(tr.snr), 15.0, 0.0))
    p1 = RadioSNR().p1_los
    steep = steeper_slope(tr, tr.source_xy, p1)
    d = np.linalg.norm(tr.xy - tr.source_xy, axis=1)
    assert np.allclose((steep.snr - tr.snr)[np.isfinite(tr.snr)],
                       (0.3 * p1 * np.log10(d))[np.isfinite(tr.snr)])
    with pytest.raises(GmflocError, match="fewer than 5"):
        early_fade(Track("r", np.arange(3.0), np.zeros((3, 2)), np.ones(3)))


def test_simulated_source_variants_move_it_where_they_say():
    beyond = sim_variant(4, "los", np.random.default_rng(2), duration_s=30)
    tr = beyond["track"]
    assert beyond["checks"]["beyond_end_m"] == pytest.approx(10.0)
    assert np.linalg.norm(tr.source_xy - tr.xy[-1]) == pytest.approx(10.0, abs=1.0)  # pose noise
    moved = sim_variant(5, "los", np.random.default_rng(2), duration_s=30)
    truth, k = moved["truth"], moved["move_step"]
    assert k == 15 and np.allclose(truth[:k], truth[0]) and np.allclose(truth[k:], truth[-1])
    assert np.linalg.norm(truth[-1] - truth[0]) == pytest.approx(5.0)
    high = sim_variant(7, "los", np.random.default_rng(2), duration_s=30)
    base = sim_variant(0, "los", np.random.default_rng(2), duration_s=30)
    assert np.all(high["z"] == 40.0)
    both = np.isfinite(high["track"].snr) & np.isfinite(base["track"].snr)
    assert np.all(high["track"].snr[both] < base["track"].snr[both])  # ≥ 40 m away now


def test_the_z_log_has_a_z_column(tmp_path):
    data = sim_variant(7, "los", np.random.default_rng(3), duration_s=10)
    path = write_z_log(tmp_path / "z.csv", data["track"], data["z"])
    lines = path.read_text().splitlines()
    assert lines[0] == "t,robot,x,y,z,snr" and len(lines) == 11
    assert all(line.split(",")[4] == "40.0" for line in lines[1:])
    assert json.loads(path.with_suffix(".json").read_text())["assignment"] == {"r1": "s1"}


def test_quick_cli_run_reports_every_variant_and_method(tmp_path, capsys):
    p = Parser(prog="gmfloc radio")
    add_stress_action(p.add_subparsers(parser_class=Parser))
    argv = ["stress", "--out", str(tmp_path), "--quick", "--json"]
    args = p.parse_args(argv)
    assert args._radio(args, ["radio", *argv]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep == json.loads((tmp_path / "stress.json").read_text())
    assert "## 5. source-moves-5m" in (tmp_path / "stress.md").read_text()
    assert rep["particles"] == 50 and rep["quick"] and rep["failures"] == []
    assert set(rep["variants"]) == {str(v) for v in VARIANTS}
    for vid, v in rep["variants"].items():
        d = v["data"]["los"]
        assert set(d["methods"]) == {"gmf", "pf", "pgm-ds", "pgm-du", "ekf", "gmf+offset",
                                     "gmf+slope", "gmf+generic", "gmf+walls",
                                     "baseline-strongest"}
        for name, m in d["methods"].items():
            if "status" in m:
                assert m["status"].startswith("not available")
                continue
            extra = ({"recovery_s", "recovered_seeds", "back_s", "back_seeds"}
                     if vid == "5" else set())
            assert set(m) == METHOD_KEYS | extra
            assert m["final_error_m"] >= 0 and m["mean_error_m"] >= 0
            assert (m["coverage95"] is None) == (name == "baseline-strongest")
        if vid == "7":
            assert d["status"] == "ok" or d["status"].startswith("needs the z column")
    checks = {k: v["data"]["los"]["checks"] for k, v in rep["variants"].items()}
    assert checks["1"]["rows_after"] == 10 * checks["1"]["rows_before"] + 2 * 60
    assert checks["2"]["mean_change_db"] == -30.0
    assert checks["3"]["changed_fraction"] == pytest.approx(0.05, abs=0.02)
    assert checks["4"]["beyond_end_m"] == pytest.approx(10.0)
    assert checks["5"]["moved_m"] == pytest.approx(5.0)
    assert checks["6"]["mean_change_db"] == 15.0 and checks["6"]["changed_fraction"] == 1.0
    assert checks["7"]["height_m"] == 40.0
    assert rep["variants"]["5"]["data"]["los"]["methods"]["gmf"]["recovered_seeds"] in (0, 1)
    for vid, c in checks.items():  # every simulated variant says how much it sees its source
        assert 0.0 <= c["los_fraction"] <= 1.0, vid


def test_methods_name_a_filter_and_a_model_wrapper():
    assert split_method("gmf+offset") == ("gmf", "offset")
    assert split_method("pf+slope") == ("pf", "slope") and split_method("ekf") == ("ekf", None)
    with pytest.raises(GmflocError, match="NAME\\+offset"):
        split_method("gmf+height")


def test_the_walls_method_runs_the_map_aware_model_on_the_simulator_only(monkeypatch):
    """``gmf+walls``: the map-aware model on the scenario's floor plan with the map-aware
    GMF preset (the real data sets have no map: there it is "not available")."""
    import gmfloc.studies.stress as stress
    from gmfloc.models.walls import WithWalls
    from gmfloc.radio.localize import WALLS_GMF

    seen = []
    real = stress.localize_track

    def spy(track, name, n, rng, prior, model=None, options=None, **kw):
        seen.append((type(model), dict(options or {})))
        return real(track, name, n, rng, prior, model=model, options=options, **kw)

    monkeypatch.setattr(stress, "localize_track", spy)
    rep = run_stress(variants=[0], datasets=["los"], filters=["gmf", "gmf+walls"],
                     n_particles=50, quick=True)
    m = rep["variants"]["0"]["data"]["los"]["methods"]
    assert "status" not in m["gmf+walls"] and m["gmf+walls"]["final_error_m"] >= 0
    assert [t for t, _ in seen] == [stress.RadioSNR, WithWalls]
    assert seen[1][1]["bandwidth"] == WALLS_GMF["bandwidth"] != seen[0][1].get("bandwidth")
    assert split_method("pf+walls") == ("pf", "walls")


def test_bad_input():
    with pytest.raises(GmflocError, match="variants"):
        run_stress([9], ["los"])
    with pytest.raises(GmflocError, match="datasets"):
        run_stress([1], ["mars"])
    with pytest.raises(GmflocError):
        run_stress([1], ["los"], ["nope"])


def test_committed_robustness_page_quotes_its_results():
    """docs/results/robustness.md holds the summary tables of the committed run
    docs/results/robustness/stress.json, every variant on every data set it applies to."""
    from pathlib import Path

    from gmfloc.studies.stress_report import clean_table, summary_table

    root = Path(__file__).resolve().parents[2] / "docs" / "results"
    report = json.loads((root / "robustness" / "stress.json").read_text())
    doc = (root / "robustness.md").read_text()
    assert report["particles"] == 1000 and not report["quick"] and report["failures"] == []
    assert report["command"] in doc
    assert set(report["variants"]) == {str(v) for v in VARIANTS}
    for v in report["variants"].values():
        assert set(v["data"]) >= {"los", "nlos"}
    for ds in ("los", "nlos", "kolakowski-ble-flat", "danis-ble-tracks", "powder-frs-walking"):
        assert summary_table(report, ds) in doc, ds
    # the ten-seed run of the simulated variants: its tables against the unchanged data
    ten = json.loads((root / "robustness" / "targets" / "stress.json").read_text())
    assert ten["seeds"] == 10 and ten["failures"] == [] and not ten["quick"]
    assert " ".join(ten["command"].split()) in " ".join(doc.replace("\\\n", " ").split())
    for ds in ("los", "nlos"):
        assert clean_table(ten, ds) in doc, ds


def test_seed_table_applies_3_m_or_20_percent():
    from gmfloc.studies.stress_report import format_report, seed_table

    def m(finals):
        return {"final_error_m": sum(finals) / len(finals), "mean_error_m": 1.0,
                "coverage95": 0.9, "mean_nees": 2.0, "final_error_m_by_seed": finals}

    rep = {"filters": ["gmf"], "variants": {"0": {"name": "none", "description": "d", "data": {
        "los": {"status": "ok", "checks": {}, "seeds": [1, 2],
                "methods": {"gmf": m([10.0, 12.9]), "pf": m([1.0, 5.0]),
                            "ekf": m([50.0, 62.0])}}}}}}
    rows = [[c.strip() for c in r.strip("| ").split("|")]
            for r in seed_table(rep).splitlines()[2:]]
    assert [r[4:] for r in rows] == [["2.90", "3.00", "yes"], ["4.00", "3.00", "**no**"],
                                      ["12.00", "11.20", "**no**"]]
    assert "## Seed stability: 1 of 3 stable" in format_report(rep)
    single = {k: v for k, v in m([1.0]).items() if k != "final_error_m_by_seed"}
    one = {"filters": ["gmf"], "variants": {"0": {**rep["variants"]["0"], "data": {"los": {
        **rep["variants"]["0"]["data"]["los"], "methods": {"gmf": single}}}}}}
    assert seed_table(one) == "" and "Seed stability" not in format_report(one)
    # a simulated data set is simulated afresh from each seed: not a seed-stability row
    sim = {**rep, "variants": {"0": {**rep["variants"]["0"], "data": {"los": {
        **rep["variants"]["0"]["data"]["los"], "seed_changes_data": True}}}}}
    assert seed_table(sim) == ""


def test_clean_table_sets_each_variant_against_the_unchanged_data():
    """Final error over the unchanged data's (bold beyond 1.25×); the source beyond the
    path (4) as a difference in metres (bold beyond +5 m); no table without variant 0."""
    from gmfloc.studies.stress_report import clean_table, format_report

    def v(name, finals):
        return {"name": name, "description": "d", "data": {"los": {
            "status": "ok", "checks": {}, "seeds": [1], "methods": {
                k: {"final_error_m": f, "mean_error_m": 1.0, "coverage95": 0.9,
                    "mean_nees": 2.0} for k, f in finals.items()}}}}

    rep = {"filters": ["gmf", "pf"], "variants": {
        "0": v("none", {"gmf": 2.0, "pf": 4.0}),
        "3": v("junk", {"gmf": 2.5, "pf": 5.2}),
        "4": v("beyond", {"gmf": 7.0, "pf": 9.5})}}
    rows = [[c.strip() for c in r.strip("| ").split("|")]
            for r in clean_table(rep, "los").splitlines()]
    assert rows[0] == ["method", "3 junk", "4 beyond"]
    assert rows[2:] == [["GMF", "1.25×", "+5.0 m"], ["PF", "**1.30×**", "**+5.5 m**"]]
    assert "## Against the unchanged data on los" in format_report(rep)
    assert clean_table(rep, "nlos") == ""
    assert clean_table({**rep, "variants": {"3": rep["variants"]["3"]}}, "los") == ""


def test_the_recovery_column_says_how_many_seeds_recovered():
    from gmfloc.studies.stress_report import variant_table

    def m(r, n, b, nb):
        return {"final_error_m": 1.0, "mean_error_m": 1.0, "coverage95": 0.9,
                "mean_nees": 2.0, "recovery_s": r, "recovered_seeds": n, "back_s": b,
                "back_seeds": nb}

    v = {"data": {"los": {"seeds": [1, 2, 3], "methods": {
        "gmf": m(40.0, 2, 20.0, 3), "pf": m(None, 0, 30.0, 1)}}}}
    rows = [[c.strip() for c in r.strip("| ").split("|")]
            for r in variant_table(v).splitlines()[2:]]
    assert [r[-2:] for r in rows] == [["40 (2 of 3 seeds)", "20 (3 of 3 seeds)"],
                                      ["never", "30 (1 of 3 seeds)"]]


def test_the_moved_source_s_two_return_times():
    """``recovery_s``: back within the tolerance to the end; ``back_s``: the first return
    that lasts ``hold`` steps, also when the error leaves the tolerance again later."""
    from gmfloc.studies.stress import _recovery_s

    t = np.arange(100.0)
    err = np.full(100, 1.0)
    err[50:60] = 5.0  # the move at 50: 10 s off, then back ...
    err[90:95] = 3.0  # ... and a wobble beyond the 2.5 m tolerance near the end
    assert _recovery_s(t, err, 50) == 45.0
    assert _recovery_s(t, err, 50, hold=20) == 10.0
    err[95:] = 3.0  # off at the end: never back to stay, but back for 20 s at 60
    assert _recovery_s(t, err, 50) is None and _recovery_s(t, err, 50, hold=20) == 10.0
    err[60:90] = 3.0  # never back for 20 steps in a row
    assert _recovery_s(t, err, 50, hold=20) is None
    assert _recovery_s(t, np.ones(100), 50) == 0.0 == _recovery_s(t, np.ones(100), 50, 20)


def test_several_seeds_keep_each_seeds_final_error(tmp_path, capsys):
    p = Parser(prog="gmfloc radio")
    add_stress_action(p.add_subparsers(parser_class=Parser))
    argv = ["stress", "--out", str(tmp_path), "--quick", "--json", "--seeds", "2",
            "--variants", "0", "--filters", "gmf"]
    args = p.parse_args(argv)
    assert args._radio(args, ["radio", *argv]) == 0
    rep = json.loads(capsys.readouterr().out)
    los = rep["variants"]["0"]["data"]["los"]
    g = los["methods"]["gmf"]
    assert len(g["final_error_m_by_seed"]) == 2
    assert g["final_error_m"] == pytest.approx(sum(g["final_error_m_by_seed"]) / 2)
    # the simulator draws new data for each seed: no seed-stability row for it
    assert los["seed_changes_data"] is True
    assert "## Seed stability" not in (tmp_path / "stress.md").read_text()


def test_an_option_over_the_preset_reaches_every_method_of_its_filter(tmp_path, capsys):
    """``--option gmf.KEY=VALUE`` stresses a preset change: the plain and the offset GMF run
    with it (their numbers change), the JSON records it, a bad option is refused first."""
    p = Parser(prog="gmfloc radio")
    add_stress_action(p.add_subparsers(parser_class=Parser))

    def run(*extra):
        argv = ["stress", "--out", str(tmp_path), "--quick", "--json", "--variants", "0",
                "--filters", "gmf,gmf+offset", *extra]
        args = p.parse_args(argv)
        assert args._radio(args, ["radio", *argv]) == 0
        return json.loads(capsys.readouterr().out)

    base, wide = run(), run("--option", "gmf.bandwidth=1.0")
    assert base["options"] == {} and wide["options"] == {"gmf": {"bandwidth": 1.0}}
    for m in ("gmf", "gmf+offset"):
        a = base["variants"]["0"]["data"]["los"]["methods"][m]
        b = wide["variants"]["0"]["data"]["los"]["methods"][m]
        assert a["final_error_m"] != b["final_error_m"]
    argv = ["stress", "--out", str(tmp_path), "--quick", "--option", "gmf.bandwidth=-1"]
    args = p.parse_args(argv)
    with pytest.raises(Exception, match="bandwidth"):
        args._radio(args, ["radio", *argv])


def test_the_generic_method_is_blind_to_the_readings_scale(tmp_path):
    """``gmf+generic`` (the generic model, its offset's prior centred on the first
    reading) gives the same figures on variant 6 (every reading 15 dB higher) as on the
    unchanged data, where the fixed-power GMF is thrown off."""
    from gmfloc.studies.stress import run_stress

    rep = run_stress(variants=[0, 6], datasets=["los"], filters=["gmf", "gmf+generic"],
                     n_particles=100, n_seeds=1, quick=True, workers=1, tmp_dir=tmp_path)
    m0, m6 = (rep["variants"][v]["data"]["los"]["methods"] for v in ("0", "6"))
    assert m6["gmf+generic"]["final_error_m"] == pytest.approx(
        m0["gmf+generic"]["final_error_m"], abs=1e-6)
    assert m6["gmf"]["final_error_m"] != pytest.approx(m0["gmf"]["final_error_m"], abs=0.1)


@pytest.mark.real_data
def test_a_logs_junk_is_the_same_for_every_seed(tmp_path):
    """On a real log the seeds differ in the filters' draws only: variant 3's junk is drawn
    from one fixed seed, so the deterministic strongest-reading baseline ends where it ends
    whatever the seed (with the junk drawn per seed it moved by metres: 12.1 / 9.4 / 13.1 m
    on Daniş)."""
    from gmfloc.studies.stress import run_stress

    rep = run_stress(variants=[3], datasets=["danis-ble-tracks"], filters=["ekf"],
                     n_particles=10, n_seeds=2, tmp_dir=tmp_path)
    d = rep["variants"]["3"]["data"]["danis-ble-tracks"]
    finals = d["methods"]["baseline-strongest"]["final_error_m_by_seed"]
    assert len(finals) == 2 and finals[0] == finals[1]
    assert d["checks"]["changed_fraction"] == pytest.approx(0.05, abs=0.02)
