"""A detection before the first contact is a false alarm, never a negative delay: one rule
(safereflex.delays.detection_delay) for simulate, reproduce and tune.

- The rule itself: detections before the contact are counted as false alarms, the delay is the
  first detection at or after the contact; no contact: every detection is a false alarm.
- simulate: thresholds inside the noise floor alarm before the push; the summary says FALSE
  ALARM, counts it, and its delay is that of the push's own detection (>= 0) or none.
- reproduce: a balloon run with a detector that fires before the touch reports a false alarm
  and no delay; the calibrated run a positive delay and no false alarm.
- tune: a probe motion that alarms before its touch gets the delay of its alarm after the touch.
"""

import json

import numpy as np
import pytest

import safereflex
from safereflex import cli, reproduce
from safereflex import config as C
from safereflex import simulate as S
from safereflex import tune as T
from safereflex.delays import detection_delay

from conftest import ROOT

RIGID = ROOT / "examples" / "configs" / "lwr3_rigid_push.toml"


def test_the_rule():
    d = detection_delay([0.55, 0.2, 0.3], 0.5)
    assert d == {"false_alarms": 2, "first_false_alarm_s": 0.2, "detection_s": 0.55, "delay_s": pytest.approx(0.05)}
    assert detection_delay([0.5], 0.5)["delay_s"] == 0.0  # the same sample: no false alarm
    assert detection_delay([0.1], 0.5) == {"false_alarms": 1, "first_false_alarm_s": 0.1, "detection_s": None,
                                           "delay_s": None}
    assert detection_delay([0.1, 0.7], None)["false_alarms"] == 2  # nothing touched: every detection is false
    assert detection_delay([], 0.5) == {"false_alarms": 0, "first_false_alarm_s": None, "detection_s": None,
                                        "delay_s": None}


def test_simulate_reports_a_detection_before_the_push_as_a_false_alarm(tmp_path, capsys):
    path = tmp_path / "jumpy.toml"  # thresholds far inside the noise and discretisation floor
    path.write_text(RIGID.read_text().replace("r_low_fraction = 0.05", "r_low = 0.005")
                    .replace("model_uncertainty = 0.05", "model_uncertainty = 0.0"))
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["first_contact_s"] == pytest.approx(0.4, abs=2e-3)
    assert s["detection_time_s"] < s["first_contact_s"]  # the first detection precedes the push ...
    assert s["false_alarms"] >= 1 and s["first_false_alarm_s"] == s["detection_time_s"]
    assert s["detection_delay_s"] is None or s["detection_delay_s"] >= 0  # ... and is no negative delay
    assert "FALSE ALARM" in out and "ms after the first contact" not in out.split("FALSE ALARM")[0]
    # the example itself: no false alarm, a positive delay
    cfg = C.load_config(RIGID)
    s = S.summarize(cfg, S.simulate(cfg))
    assert s["false_alarms"] == 0 and 0 < s["detection_delay_s"] < 0.05


@pytest.mark.parametrize("jumpy", [False, True], ids=["calibrated", "threshold-in-the-noise"])
def test_reproduce_balloon_false_alarm_has_no_delay(jumpy):
    model = safereflex.models.lwr3()
    cfg = reproduce.balloon_config(model, "fast", 0)  # strategy 0: the arm goes on and touches the balloon
    if jumpy:  # the sensor noise (0.1 N m) alone exceeds 0.02 N m
        cfg.pipeline.detection.r_low = np.full(7, 0.02)
        cfg.pipeline.supervisor.r_stop = 0.005
    m = reproduce.balloon_metrics(reproduce.simulate(model, cfg), "fast", 0)
    assert m["first_contact_s"] is not None and m["false_alarm"] == jumpy
    if jumpy:
        assert m["detected_at_s"] < m["first_contact_s"] and m["detection_delay_s"] is None
        assert "| false alarm |" in reproduce.balloon_table([m])
    else:
        assert m["detection_delay_s"] == pytest.approx(m["detected_at_s"] - m["first_contact_s"]) and \
            0 < m["detection_delay_s"] < 0.05


def test_tune_probe_alarm_before_the_touch_is_not_a_negative_delay():
    t = np.arange(40) * 1e-3
    r = np.zeros((40, 2))
    r[5, 0] = 2.0     # noise over the threshold before the touch (sample 10)
    r[15:, 1] = 2.0   # the contact, seen from sample 15
    probe = {"t": t, "r": r, "dynamic": np.zeros_like(r)}
    free = {"t": t, "r": np.where(np.arange(40)[:, None] == 5, r, 0.0), "dynamic": np.zeros_like(r)}
    result = {"free_motion": free, "probe_motion": probe, "touch_index": 10}
    alarm, delay = T.arm({"thresholds.min_samples": 1}, result, np.ones(2))
    assert alarm  # the free motion's false alarm (the same noise up to the touch)
    assert delay == pytest.approx(t[15] - t[10])


def test_a_coarse_record_never_turns_a_detection_after_the_touch_into_a_false_alarm(tmp_path):
    """With record_every = 50 the recorded first touch lags the true one by up to 49 ticks; a
    detection inside that gap is still a detection (its delay counted from the earliest tick the
    touch could have been), and the delay is the same as with every tick recorded, to a record
    interval."""
    fine = C.load_config(RIGID)
    coarse = fine.with_values({"simulation.record_every": 50})
    a, b = (S.summarize(c, S.simulate(c)) for c in (fine, coarse))
    assert a["false_alarms"] == b["false_alarms"] == 0
    assert b["detection_delay_s"] >= 0 and abs(b["detection_delay_s"] - a["detection_delay_s"]) < 50e-3
