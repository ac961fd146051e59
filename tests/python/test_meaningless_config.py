"""Configurations valid key by key but meaningless as a whole get an error naming the key (exit
code 2 from the command line, nothing written) or, when only a part is ignored, a warning:

- a trace of one sample (a rate or record_every that leaves one), a debounce longer than the run;
- what starts after the end of the run: a push, the motion, a balloon placed on the path where
  the probe arrives after the end, a bus or sensor delay longer than the run; a push that ends
  after the run is cut off (warning);
- two settings of one thing where one would be dropped: thresholds.r_low with r_low_fraction;
- settings nothing uses: K_R under a strategy without a reflex, a payload offset without a
  payload, a noise scale without noise, a speed range for a motion that does not move (warnings);
- replay's gap factor <= 1 (every step, or the median one, a gap).
"""

import warnings

import numpy as np
import pytest

from safereflex import cli, logs
from safereflex import config as C

from conftest import ROOT

RIGID = (ROOT / "examples" / "configs" / "lwr3_rigid_push.toml").read_text()
BALLOON = (ROOT / "examples" / "configs" / "lwr3_balloon_strategy3.toml").read_text()
CENTRE = 'centre = [0.12537243310710064, -0.5894024562962109, 0.6152646021341669]'


def edit(text, *pairs):
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    return text


ERRORS = [
    ("one-sample-record", edit(RIGID, ("rate_hz = 1000.0", "rate_hz = 1000.0\nrecord_every = 1000")),
     "simulation.record_every = 1000: expected at most 999 (the run has 1000 ticks"),
    ("one-tick-rate", edit(RIGID, ("rate_hz = 1000.0", "rate_hz = 1.0")),
     "simulation.rate_hz = 1.0: expected a rate giving at least 2 ticks"),
    ("debounce-longer-than-run", edit(RIGID, ("model_uncertainty = 0.05", "model_uncertainty = 0.05\nmin_samples = 5000")),
     "thresholds.min_samples = 5000: expected at most 1000"),
    ("push-after-end", edit(RIGID, ("t0 = 0.4", "t0 = 1.5"), ("t1 = 0.6", "t1 = 1.8")),
     "contacts[0].t0 = 1.5: expected a start before the end of the run"),
    ("motion-after-end", edit(RIGID, ("speed_deg_s = 30.0", "speed_deg_s = 30.0\nt_start = 1.0")),
     "trajectory.t_start = 1.0: expected a time before the end of the run"),
    ("balloon-reached-after-end", edit(BALLOON, (CENTRE, "path_fraction = 0.9"), ("duration = 1.2", "duration = 0.4")),
     "contacts[0].path_fraction = 0.9: expected a point of the path reached before the end of the run"),
    ("bus-delay-longer-than-run", edit(BALLOON, ("delay_ticks = 15", "delay_ticks = 4000"), ("duration = 1.2", "duration = 1.0")),
     "reaction.delay_ticks = 4000: expected fewer than the run's 3000 ticks"),
    ("threshold-given-twice", edit(RIGID, ("r_low_fraction = 0.05", "r_low_fraction = 0.05\nr_low = 5.0")),
     "thresholds.r_low and thresholds.r_low_fraction are both given; expected one of them"),
]


@pytest.mark.parametrize("name, text, message", ERRORS, ids=[e[0] for e in ERRORS])
def test_meaningless_configurations_exit_2_naming_the_key(name, text, message, tmp_path, capsys):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    with pytest.raises(C.ConfigError, match=None) as e:
        C.load_config(path)
    assert message in str(e.value)
    code = cli.main(["simulate", str(path), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


WARNINGS = [
    ("push-cut-off", edit(RIGID, ("t1 = 0.6", "t1 = 1.3")),
     "contacts[0].t1 = 1.3 s is after the end of the run (simulation.duration = 1 s): the push is cut off there"),
    ("reflex-gain-unused", edit(BALLOON, ("strategy = 3", "strategy = 1")),
     "reaction.K_R is given but reaction.strategy = 1 does not use it"),
    ("payload-offset-without-payload", RIGID + "\n[tune]\npayload_offset = [0.0, 0.0, 0.1]\n",
     "tune.payload_offset is given but tune.payload_kg = 0"),
    ("noise-scale-without-noise", edit(RIGID, ("position_noise = 1e-5", "position_noise = 0.0"),
                                       ("velocity_noise = 1e-3", "velocity_noise = 0.0"))
     + "\n[tune]\nnoise_scale = [0.5, 2.0]\n", "tune.noise_scale is given but sensors.position_noise and "
                                              "sensors.velocity_noise are 0"),
    ("speed-range-without-motion", edit(RIGID, ("end_deg = [10, 55, 0, -45, 0, 30, 0]\n", ""))
     + "\n[tune]\nspeed_deg_s = [20.0, 40.0]\n", "tune.speed_deg_s is given but the trajectory does not move"),
]


@pytest.mark.parametrize("name, text, message", WARNINGS, ids=[w[0] for w in WARNINGS])
def test_ignored_parts_are_warned(name, text, message, tmp_path):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    with pytest.warns(C.ConfigWarning) as caught:
        C.load_config(path)
    assert any(message in str(w.message) for w in caught), [str(w.message) for w in caught]


def test_the_command_line_prints_a_warning_as_one_line(tmp_path, capsys):
    path = tmp_path / "cut.toml"
    path.write_text(WARNINGS[0][1])
    assert cli.main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert f"safereflex: warning: {path}: {WARNINGS[0][2]}" in err and "ConfigWarning" not in err


def test_one_setting_of_the_thresholds_in_the_effective_configuration(tmp_path):
    cfg = C.loads_config(RIGID, base_dir=ROOT / "examples" / "configs")
    assert "thresholds.r_low_fraction" not in cfg.values  # the effective file has r_low alone
    assert np.allclose(cfg["thresholds.r_low"], 0.05 * cfg.model.tau_max)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # reading it back: neither an error nor a warning
        again = C.loads_config(cfg.to_toml())
    assert again.same_as(cfg)


@pytest.mark.parametrize("factor", ["0", "-1", "1", "nan", "inf"])
def test_replay_gap_factor_must_exceed_1(factor, tmp_path, capsys):
    path = tmp_path / "run.csv"
    t = np.arange(50) * 1e-3
    z = np.zeros((50, 7))
    logs.save_csv(path, t, {"q": z, "qd": z, "tau": z})
    code = cli.main(["replay", str(path), "--robot", "lwr3", "--gap-factor", factor, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "--gap-factor" in err and "expected a finite number > 1" in err, err
    with pytest.raises(ValueError, match="gap_factor"):
        logs.load_log(path, gap_factor=float(factor))


@pytest.mark.parametrize("path", sorted((ROOT / "examples" / "configs").glob("*.toml")), ids=lambda p: p.name)
def test_the_examples_and_their_effective_configurations_warn_of_nothing(path, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cfg = C.load_config(path)
        (tmp_path / "effective.toml").write_text(cfg.to_toml())
        C.load_config(tmp_path / "effective.toml")
