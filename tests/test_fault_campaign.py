"""The randomized fault campaign (executive.campaign.faults, run by bench/faults.py) in short: chosen plans covering Ctrl-C, kill -9 with
--resume, robot and camera faults, on a LocalCluster of 2 processes; `-m slow` runs 200 random plans."""

from __future__ import annotations

import json
import pathlib

import pytest

pytest.importorskip("distributed")

from executive.campaign import faults as bench  # noqa: E402
from executive.campaign import Campaign, Variation, run_campaign  # noqa: E402

TASK = pathlib.Path(__file__).resolve().parents[1] / "tasks" / "line3.yaml"


PLANS = {
    "kill9": [{"kind": "kill9", "tick": 900}],
    "sigint": [{"kind": "sigint", "tick": 300}, {"kind": "timeout", "camera": "global", "frames": 2, "when": {"tick": 5}}],
    "estop": [{"kind": "occlusion", "camera": "local", "frames": 12,
               "when": {"running": "*/station[020812]/*/fine_servo", "occurrence": 1}},
              {"kind": "emergency_stop", "when": {"running": "*/station[010812]/*/coarse", "occurrence": 1}}],
}


def test_chosen_plans_keep_every_invariant(tmp_path):
    """Each plan's run: journal-checked safety holds, exit codes match, kill -9 then --resume finishes."""
    base = bench.fault_campaign(TASK, 3, 0)
    variations = [Variation(name, 1000 + k, faults=bench.faults_document(plan), tags={"plan": plan})
                  for k, (name, plan) in enumerate(PLANS.items())]
    campaign = Campaign(base.task, variations, run=base.run, summary_json=False, timeout_s=600.0)
    results = {r["key"]: r for r in run_campaign(campaign, tmp_path / "runs.jsonl", workers=2, progress=None)}
    summary = bench.summarise(list(results.values()))
    assert summary["violations"] == [], json.dumps(summary["violations"], indent=1)[:3000]
    assert summary["runs"] == 3 and summary["moves_checked"] > 0
    assert results["kill9"]["first"]["exit_code"] == -9 and results["kill9"]["resumed"]["exit_code"] == 0
    assert results["kill9"]["resumed"]["aligned"] == 3
    assert results["sigint"]["process_fault_fired"] and results["sigint"]["first"]["halt"] == "SIGINT"
    assert results["sigint"]["first"]["exit_code"] == 130  # interrupted (Ctrl-C)
    assert results["estop"]["first"]["exit_code"] == 3
    assert "emergency stop" in results["estop"]["first"]["first_fault"]["message"]


def test_plans_are_drawn_from_the_seed():
    """The same seed draws the same plan: 1-3 faults, at most one process fault, in faults/1 form."""
    plans = [bench.draw_plan(seed) for seed in range(200)]
    assert plans == [bench.draw_plan(seed) for seed in range(200)]
    assert all(1 <= len(plan) <= 3 for plan in plans)
    assert all(sum(f["kind"] in bench.PROCESS_KINDS for f in plan) <= 1 for plan in plans)
    kinds = {f["kind"] for plan in plans for f in plan}
    assert set(bench.CAMERA_KINDS) | set(bench.ROBOT_KINDS) | set(bench.PROCESS_KINDS) <= kinds
    from executive.faults import parse_faults

    for plan in plans[:50]:
        document = bench.faults_document(plan)
        if document is not None:
            assert len(parse_faults(document).faults) == sum(f["kind"] not in bench.PROCESS_KINDS for f in plan)


@pytest.mark.slow
def test_two_hundred_random_plans(tmp_path):
    """200 random plans: no violation of any invariant."""
    results = run_campaign(bench.fault_campaign(TASK, 14, 200), tmp_path / "runs.jsonl", progress=None)
    summary = bench.summarise(results)
    assert summary["runs"] == 200
    assert summary["violations"] == [], json.dumps(summary["violations"][:5], indent=1)
