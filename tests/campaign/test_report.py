"""Campaign report: summary.json keys and aggregation rules, report.md sections, PNG figures."""

from __future__ import annotations

import json
import math

import pytest

from hrc_ompl.campaign.report import SUMMARY_KEYS, load_rows, write_report
from hrc_ompl.campaign.runner import CampaignStore, TrialSpec, run_campaign

KIN = {"plant": "kinematic", "latency": "fixed"}


def test_report_summary_and_figures(tmp_path, far_scene, near_scene):
    specs = [TrialSpec(near_scene, m, 0, **KIN) for m in ("constant_velocity", "ssm")]
    specs += [TrialSpec(far_scene, "constant_velocity", 0, **KIN)]
    specs += [TrialSpec(far_scene, "constant_velocity", 0, fault="dropout", **KIN)]
    run_campaign(specs, tmp_path, backend="inline", progress=False)
    summary = write_report(tmp_path, command="hrc-ompl scenarios --test")
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    res = on_disk["results"]
    assert set(res) == {"constant_velocity", "ssm"}
    assert set(res["constant_velocity"]) == {"near", "far", "all"}
    for method, by in res.items():
        for scenario, s in by.items():
            for key in SUMMARY_KEYS:
                assert key in s, (method, scenario, key)
    cv = res["constant_velocity"]
    assert cv["all"]["trials"] == 2
    assert cv["near"]["trials"] == 1
    assert cv["all"]["min_clearance_m"] == pytest.approx(
        min(cv["near"]["min_clearance_m"], cv["far"]["min_clearance_m"])
    )
    assert cv["near"]["plan_latency_p95_s"] == pytest.approx(0.1)  # fixed latency model
    assert 0.0 <= cv["all"]["contact_rate"] <= 1.0
    assert "dropout" in on_disk["faults"]["constant_velocity"]
    md = (tmp_path / "report.md").read_text()
    for heading in (
        "Table 1: planning time per method",
        "Table 2: performance metrics",
        "Per-scenario breakdown",
        "Person-initiated intrusions",
        "## Faults",
        "Baselines against ours",
    ):
        assert heading in md
    for png in (
        "clearance_by_method.png",
        "plan_latency_hist.png",
        "apf_timeline.png",
        "faults.png",
    ):
        p = tmp_path / png
        assert p.exists(), png
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    df = load_rows(tmp_path)
    assert len(df) == 4
    assert df["completed"].dtype == bool


def _base_row() -> dict:
    """The columns every hand-made row needs."""
    return dict(
        status="ok",
        fault="none",
        tau=20.0,
        d_th_m=0.6,
        plant="kinematic",
        latency_mode="fixed",
        clearance_target_m=0.25,
        scenario="A",
        method="ours",
        completed=True,
        ticks=100,
        tick_misses=0,
        plan_calls=0,
        replans=0,
        replans_committed=0,
        holds=0,
        protective_stops=0,
        intervened=False,
        fault_holds=0,
        fault_detected=False,
        nodes_explored_mean=math.nan,
        nodes_used_mean=math.nan,
        loop_rate_hz=10.0,
        hold_time_s=0.0,
        ssm_margin_min_m=0.3,
        wall_time_s=1.0,
        plan_wall_p95_s=math.nan,
        task_time_s=5.0,
        time_to_recover_s=math.nan,
    )


def test_summary_aggregates_and_separates_intrusions(tmp_path):
    """Aggregation rules on hand-made rows (no trials run)."""
    store = CampaignStore(tmp_path)
    base = _base_row()
    rows = [
        dict(
            base,
            trial_id="a0",
            seed=0,
            contact=False,
            min_clearance_m=0.40,
            person_intrusion=False,
            missed_hazard=False,
            task_time_overhead=0.1,
            pred_to_act_p95_s=0.02,
        ),
        dict(
            base,
            trial_id="a1",
            seed=1,
            contact=True,
            min_clearance_m=-0.01,
            person_intrusion=True,
            missed_hazard=False,
            task_time_overhead=0.3,
            pred_to_act_p95_s=0.04,
        ),
        dict(
            base,
            trial_id="a2",
            seed=2,
            contact=False,
            min_clearance_m=0.30,
            completed=False,
            person_intrusion=False,
            missed_hazard=False,
            task_time_overhead=math.nan,
            pred_to_act_p95_s=0.03,
        ),
        dict(
            base,
            trial_id="t10",
            seed=0,
            tau=10.0,
            contact=False,
            min_clearance_m=0.5,
            person_intrusion=False,
            missed_hazard=False,
            task_time_overhead=0.5,
            pred_to_act_p95_s=0.02,
            intervened=True,
        ),
    ]
    for r in rows:
        store.append(r)
    s = write_report(tmp_path, tau=20.0, d_th_m=0.6)
    a = s["results"]["ours"]["A"]
    assert a["trials"] == 3
    assert a["contact_rate"] == pytest.approx(1 / 3)
    assert a["min_clearance_m"] == pytest.approx(-0.01)
    assert a["min_clearance_excl_intrusions_m"] == pytest.approx(0.30)
    assert a["intrusion_trials"] == 1
    assert a["task_time_overhead"] == pytest.approx(0.2)  # completed trials only
    assert a["pred_to_act_p95_s"] == pytest.approx(0.04)
    assert a["completed_rate"] == pytest.approx(2 / 3)
    assert [i["trial_id"] for i in s["intrusions"]] == ["a1"]
    pts = s["sweep"]["tau"]["ours"]
    assert [p["tau"] for p in pts] == [10.0, 20.0]
    assert pts[0]["intervention_rate"] == 1.0
    assert pts[1]["intervention_rate"] == 0.0
    assert (tmp_path / "sensitivity.png").exists()


def test_intrusion_section_lists_the_evidence_and_the_reclassified_trials(tmp_path):
    """Person-initiated trials and those the arm-motion rule took from the state rule."""
    store = CampaignStore(tmp_path)
    common = dict(_base_row(), contact=False, task_time_overhead=0.1, pred_to_act_p95_s=0.02)
    rows = [
        dict(common, trial_id="p", seed=0, min_clearance_m=0.2, breach_s=1.2,
             person_intrusion=True, person_intrusion_state_rule=True, missed_hazard=False,
             breach_states="hold+replan", breach_arm_closing_max_mps=0.0008,
             breach_person_approach_max_mps=0.7),
        dict(common, trial_id="r", seed=1, min_clearance_m=0.16, breach_s=1.3,
             person_intrusion=False, person_intrusion_state_rule=True, missed_hazard=True,
             breach_states="retreat", breach_arm_closing_max_mps=0.095,
             breach_person_approach_max_mps=1.07),
        dict(common, trial_id="n", seed=2, min_clearance_m=0.4, breach_s=0.0,
             person_intrusion=False, person_intrusion_state_rule=False, missed_hazard=False),
    ]  # fmt: skip
    for r in rows:
        store.append(r)
    s = write_report(tmp_path, tau=20.0, d_th_m=0.6)
    a = s["results"]["ours"]["A"]
    assert (a["intrusion_trials"], a["intrusion_trials_state_rule"]) == (1, 2)
    assert a["missed_hazards"] == 1
    assert a["min_clearance_excl_intrusions_m"] == pytest.approx(0.16)
    assert [i["trial_id"] for i in s["intrusions"]] == ["p"]
    assert [i["trial_id"] for i in s["intrusions_reclassified"]] == ["r"]
    assert s["intrusions"][0]["breach_states"] == "hold+replan"
    assert s["intrusions"][0]["person_approach_max_mps"] == pytest.approx(0.7)
    md = (tmp_path / "report.md").read_text()
    section = md.split("## Person-initiated intrusions")[1].split("\n## ")[0]
    assert "stopping envelope" in section
    assert "arm closing max" in section
    assert "person approach max" in section
    lines = [ln for ln in section.splitlines() if ln.startswith("| A |")]
    assert len(lines) == 2
    assert "| 0 | 200 mm | hold+replan | 0.8 mm/s | 700 mm/s |" in lines[0]
    assert "| 1 | 160 mm | retreat | 95 mm/s | 1.07e+03 mm/s |" in lines[1]
