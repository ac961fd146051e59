"""The paper's experiments, simulated (issue: reproduce Sect. V): the statements of SPEC section 3
that a correct simulation shows whatever the unpublished details, asserted on the quick
configuration (ideal sensors, balloon only); the main job runs the full one.

Asserted: strategy 0 ends near 35 N m at joint 4 (by the calibration); strategy 1 leaves the
balloon pressed, more after the fast impact; strategies 2-4 bring the contact torque to (near)
zero; at slow speed 3 reverses before 2 and travels back further; at fast speed 3 releases the
contact before 2. The output folder holds what the report promises.
"""

import json

import numpy as np
import pytest

import safereflex
from safereflex import cli, reproduce


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """The main job's command on the quick configuration, through the CLI; the rows as written."""
    out = tmp_path_factory.mktemp("reproduce")
    assert cli.main(["reproduce", "--quick", "--out", str(out)]) == 0
    rows = json.loads((out / "summary.json").read_text())
    return out, {(m["speed"], m["strategy"]): m for m in rows}, reproduce.check_against_paper(rows)


def test_strategy_0_ends_pressing_with_35_Nm(quick):
    _, by, _ = quick
    for speed in ("slow", "fast"):
        assert abs(by[(speed, 0)]["final_contact_torque4_Nm"] - 35.0) < 3.0, by[(speed, 0)]


def test_strategy_1_leaves_the_balloon_pressed_more_after_the_fast_impact(quick):
    _, by, _ = quick
    slow, fast = by[("slow", 1)]["final_contact_torque4_Nm"], by[("fast", 1)]["final_contact_torque4_Nm"]
    assert slow > 2.0 and fast > slow
    assert by[("slow", 1)]["contact_released_at_s"] is None


@pytest.mark.parametrize("strategy", [2, 3, 4])
def test_reactive_strategies_bring_the_contact_torque_to_zero(quick, strategy):
    _, by, _ = quick
    for speed in ("slow", "fast"):
        m = by[(speed, strategy)]
        assert m["final_contact_torque4_Nm"] <= 0.05 * m["peak_contact_torque4_Nm"], m
        assert m["detected_at_s"] is not None


def test_slow_strategy_3_reverses_before_2_and_travels_back_further(quick):
    _, by, _ = quick
    s2, s3 = by[("slow", 2)], by[("slow", 3)]
    assert s3["first_reversal_s"] < s2["first_reversal_s"]
    assert s3["back_travel4_deg"] > s2["back_travel4_deg"]


def test_fast_strategy_3_releases_the_contact_before_2(quick):
    _, by, _ = quick
    r3 = by[("fast", 3)]["contact_released_at_s"]
    r2 = by[("fast", 2)]["contact_released_at_s"]
    assert r3 is not None and (r2 is None or r3 < r2)


def test_the_output_folder_holds_report_summary_traces_and_config(quick):
    out, by, checks = quick
    rows = json.loads((out / "summary.json").read_text())
    assert len(rows) == 10
    fields = {"experiment", "speed", "strategy", "detected_at_s", "first_reversal_s", "contact_released_at_s",
              "contact_lost_at_s", "peak_r4_Nm", "final_r4_Nm", "peak_contact_torque4_Nm", "final_contact_torque4_Nm",
              "peak_contact_force_N", "final_contact_force_N", "max_penetration_m", "back_travel4_deg"}
    assert all(fields <= set(r) for r in rows)
    assert {r["experiment"] for r in rows} == {"balloon"}
    report = (out / "report.md").read_text()
    assert "Against the paper" in report and "balloon_fast_r4_qd4.png" in report
    for name in ("balloon_slow_r4_qd4.png", "balloon_fast_contact.png", "config.json"):
        assert (out / name).stat().st_size > 0
    trace = np.load(out / "traces" / "balloon_slow_s3.npz")
    assert trace["r"].shape[1] == 7 and trace["contact0_force"].shape[1] == 3
    assert len(checks) >= 10


def test_human_arm_is_detected_and_the_arm_stays_reactive_to_a_push():
    model = safereflex.models.lwr3()
    trace = reproduce.simulate(model, reproduce.human_config(model, 90.0))
    m = reproduce.human_metrics(trace, 90.0)
    print(m)
    assert m["detections"] >= 2          # the hit, then the push after it
    assert 3 <= m["isolated_link_index"] <= 5  # between links 4 and 6 (0-based 3 .. 5)
    assert 0.5 < m["contact_speed_m_s"] < 1.5
