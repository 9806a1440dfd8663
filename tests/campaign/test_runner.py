"""Campaign runner: rows per trial, resumability, failed trials, the CLI."""

from __future__ import annotations

import csv
import json

import pytest

from hrc_ompl.campaign.runner import (
    CampaignStore,
    TrialSpec,
    columns,
    execute_trial,
    run_campaign,
)
from hrc_ompl.campaign.scenarios import BvhMotion, ScenarioSpec, dump_scenario

KIN = {"plant": "kinematic", "latency": "fixed"}


def _specs(scene, methods=("constant_velocity", "ssm"), seeds=(0, 1)):
    return [TrialSpec(scene, m, s, **KIN) for s in seeds for m in methods]


def _lines(path):
    return path.read_text().splitlines()


class Interrupt(KeyboardInterrupt):
    pass


def test_interrupted_campaign_resumes_without_redoing_or_losing(tmp_path, far_scene):
    specs = _specs(far_scene)
    seen = []

    def stop_after_two(spec, result):
        seen.append(spec.trial_id)
        if len(seen) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_campaign(specs, tmp_path, backend="inline", progress=False, on_result=stop_after_two)
    csv_path = tmp_path / "trials.csv"
    first = _lines(csv_path)
    assert len(first) == 1 + 2  # header + the two finished trials
    assert {
        json.loads((tmp_path / "trials" / f"{s.file_stem}.json").read_text())["trial_id"]
        for s in specs[:2]
    } == set(seen)
    mtimes = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "trials").iterdir()}

    ran = []
    stats = run_campaign(
        specs,
        tmp_path,
        backend="inline",
        progress=False,
        on_result=lambda s, r: ran.append(s.trial_id),
    )
    assert stats["skipped"] == 2
    assert stats["ran"] == 2
    assert set(ran).isdisjoint(seen)  # nothing redone
    second = _lines(csv_path)
    assert second[:3] == first  # nothing lost or rewritten
    with open(csv_path, newline="") as fh:
        ids = [r["trial_id"] for r in csv.DictReader(fh)]
    assert sorted(ids) == sorted(s.trial_id for s in specs)
    for name, t in mtimes.items():
        assert (tmp_path / "trials" / name).stat().st_mtime_ns == t
    # a third run has nothing left to do
    assert run_campaign(specs, tmp_path, backend="inline", progress=False)["ran"] == 0


def test_rows_hold_every_metric_and_a_torn_line_is_repaired(tmp_path, far_scene):
    spec = TrialSpec(far_scene, "constant_velocity", 3, **KIN)
    run_campaign([spec], tmp_path, backend="inline", progress=False)
    with open(tmp_path / "trials.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(columns())
    r = rows[0]
    assert (r["scenario"], r["method"], r["seed"], r["status"]) == (
        "far",
        "constant_velocity",
        "3",
        "ok",
    )
    for key in (
        "min_clearance_m",
        "contact",
        "replans",
        "plan_latency_p95_s",
        "pred_to_act_p95_s",
        "task_time_overhead",
        "loop_rate_hz",
        "nodes_explored_mean",
        "person_intrusion",
        "missed_hazard",
        "params",
    ):
        assert key in r
    assert r["completed"] == "True"
    assert r["contact"] == "False"
    assert float(r["min_clearance_m"]) > 1.0
    assert json.loads(r["params"])["motion.position_m"][0] >= 2.0
    # a run killed in the middle of a write leaves a torn line: it is cut off on reopen
    with open(tmp_path / "trials.csv", "a") as fh:
        fh.write("far@xx|half a row")
    store = CampaignStore(tmp_path)
    assert len(store.rows()) == 1
    assert (tmp_path / "trials.csv").read_text().endswith("\n")


def test_failed_trial_is_recorded_and_retried(tmp_path):
    broken = ScenarioSpec(name="broken", motion=BvhMotion(path="/nonexistent/clip.bvh"))
    spec = TrialSpec(broken, "constant_velocity", 0, **KIN)
    res = execute_trial(spec)
    assert res["row"]["status"] == "error"
    assert "not found" in res["row"]["error"]
    stats = run_campaign([spec], tmp_path, backend="inline", progress=False)
    assert stats["errors"] == 1
    assert run_campaign([spec], tmp_path, backend="inline", progress=False)["ran"] == 1


def test_cli_runs_a_campaign_from_a_scenario_file(tmp_path, far_scene, capsys):
    from hrc_ompl.cli.main import main

    scen = dump_scenario(far_scene, tmp_path / "far.toml")
    out = tmp_path / "run"
    argv = [
        "scenarios",
        "--scenarios",
        str(scen),
        "--methods",
        "constant_velocity",
        "--trials",
        "2",
        "--plant",
        "kinematic",
        "--latency",
        "fixed",
        "--inline",
        "--no-progress",
        "--out",
        str(out),
    ]
    assert main([*argv, "--max-trials", "1"]) == 0
    assert len(_lines(out / "trials.csv")) == 2
    assert main(argv) == 0
    assert len(_lines(out / "trials.csv")) == 3
    assert (out / "report.md").exists()
    assert (out / "summary.json").exists()
    assert "constant_velocity: 2 trials" in capsys.readouterr().out
    assert main(["scenarios", "--list"]) == 0
    assert main(["scenarios", "--methods", "telepathy", "--out", str(out)]) == 1


def test_build_specs_sweep_and_faults_share_the_main_trials(far_scene):
    import argparse

    from hrc_ompl.cli.scenarios import build_specs

    args = argparse.Namespace(
        trials=2,
        seed=5,
        tau=20.0,
        d_th=0.6,
        plant="kinematic",
        latency="fixed",
        clearance_target=0.25,
        sweep=True,
        tau_grid=[10.0, 20.0],
        dth_grid=[0.6, 0.8],
        sweep_trials=1,
        fault_trials=1,
    )
    specs = build_specs(args, [far_scene], ["ours"], ["dropout", "nan"])
    ids = {s.trial_id for s in specs}
    # main: 2; sweep: tau 10 (new) + tau 20 (= main seed 5) + d_th 0.6 (= main) + d_th 0.8 (new)
    # faults: none (= main seed 5) + dropout + nan
    assert len(ids) == 2 + 2 + 2
    assert {s.seed for s in specs} == {5, 6}
    assert {s.fault for s in specs} == {"none", "dropout", "nan"}
