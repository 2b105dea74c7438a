"""S4: a scenario's path never leaks into the names of a radio study's output files."""

from __future__ import annotations

import json
from importlib import resources

import pytest
from tests.support import run_cli

from gmfloc.studies.radio import scenario_file_names


@pytest.mark.parametrize(
    "scenarios, names",
    [
        (["los", "nlos"], ["los", "nlos"]),
        (["/abs/path/los.json"], ["los"]),
        (["scen/los.json", "other/los.yaml"], ["los-0", "los-1"]),
        (["los", "x/los.json"], ["los-0", "los-1"]),
        (["../../etc/passwd"], ["passwd"]),
        (["dir/.hidden.json"], ["hidden"]),
        (["dir/a b;$(rm).json"], ["a_b_rm_"]),
        (["dir/..json"], ["scenario"]),
        (["/"], ["scenario"]),
    ],
)
def test_scenario_file_names_are_safe_file_names(scenarios, names):
    got = scenario_file_names(scenarios)
    assert got == names
    assert all("/" not in n and not n.startswith(".") and n for n in got)


@pytest.fixture
def short_scenario(tmp_path):
    """A copy of the built-in ``los`` at ``tmp_path/scen/los.json``, 20 s long."""
    spec = json.loads(resources.files("gmfloc.radio.sim").joinpath("scenarios", "los.json")
                      .read_text())
    spec["duration_s"] = 20
    (tmp_path / "scen").mkdir()
    path = tmp_path / "scen" / "los.json"
    path.write_text(json.dumps(spec))
    return path


BENCH = ["--runs", "1", "--particles", "30", "--filters", "gmf", "--workers", "1",
         "--no-progress"]


@pytest.mark.parametrize("form", ["absolute", "relative"])
def test_bench_writes_every_file_inside_out(tmp_path, short_scenario, monkeypatch, form):
    monkeypatch.chdir(tmp_path)
    scen = str(short_scenario) if form == "absolute" else "scen/los.json"
    rc, _, err = run_cli(["radio", "bench", "--scenario", scen, *BENCH, "--out", "rb"])
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "scen").iterdir()) == ["los.json"]
    out = tmp_path / "rb"
    names = {p.name for p in out.iterdir()}
    assert {"los_error.png", "los_environment.png", "los_beliefs.png"} <= names, names
    assert not any("json_" in n for n in names)
    report = json.loads((out / "results.json").read_text())
    assert list(report["scenarios"]) == [scen]  # results keyed by the scenario as given


def test_resume_after_a_failed_report_writes_inside_out(tmp_path, short_scenario, monkeypatch):
    """A report that could not be written keeps the runs; ``--resume`` then writes it,
    inside ``--out`` (before, the figure names held the scenario's path, so every
    ``--resume`` failed the same way)."""
    import gmfloc.radio.plots as plots

    monkeypatch.chdir(tmp_path)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(plots, "plot_violins", disk_full)
        rc, _, err = run_cli(["radio", "bench", "--scenario", "scen/los.json", *BENCH,
                              "--out", "rb"])
    assert rc == 1 and "--resume" in err, err
    rc, _, err = run_cli(["radio", "bench", "--resume", "rb", "--no-progress"])
    assert rc == 0, err
    assert {"los_error.png", "violin_error.png", "results.json"} <= {
        p.name for p in (tmp_path / "rb").iterdir()}
    assert sorted(p.name for p in (tmp_path / "scen").iterdir()) == ["los.json"]
