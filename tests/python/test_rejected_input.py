"""A rejected input is never half-applied (issue 8): what was in force stays in force.

- A bad drive file raises and leaves the model it was applied to unchanged (models are
  immutable; with_drive_file returns a new one only on success).
- A bad pipeline configuration raises at construction, naming the field; a pipeline already
  running with the previous configuration goes on exactly (bitwise) as an untouched twin.
- A bad TOML configuration for `safereflex simulate` exits with code 2 before anything runs
  and writes no output folder.
"""

import re

import numpy as np
import pytest

import safereflex
from safereflex import cli


def test_bad_drive_file_leaves_the_model_as_it_was(tmp_path):
    model = safereflex.models.lwr3()
    before = (model.has_drive, model.K.copy(), model.B.copy(), model.D.copy())
    bad = tmp_path / "bad.drive.toml"
    bad.write_text((safereflex.models.MODEL_DIR / "lwr3.drive.toml").read_text().replace("K = ", "K = -", 1))
    with pytest.raises(ValueError, match="bad.drive.toml"):
        model.with_drive_file(bad)
    assert model.has_drive == before[0]
    for now, then in zip((model.K, model.B, model.D), before[1:]):
        assert np.array_equal(now, then)


def _run(pipe, plant, q0, ticks, tau):
    rows = []
    for k in range(ticks):
        out = pipe.tick(plant.q, plant.qd, tau, q_d=q0, sequence=k)
        tau = out.tau_cmd
        rows.append(np.concatenate([out.r, tau]))
        plant.step(1e-3, tau, tau_K=np.array([0, -25.0, 0, 20.0, 0, 0, 0]) if 200 <= k < 240 else None)
    return np.array(rows), tau


@pytest.mark.parametrize("field, value, message", [
    ("K_I", np.full(7, -1.0), "K_I[0] = -1"),
    ("tau_rate_max", np.zeros(7), "tau_rate_max[0] = 0"),
    ("K_P", np.ones(6), "K_P: expected 7 values"),
])
def test_rejected_pipeline_config_leaves_the_running_pipeline_alone(field, value, message):
    model = safereflex.models.lwr3()
    q0 = np.array([0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3])
    runs = []
    for attempt_bad in (False, True):
        pipe, plant = safereflex.RigidPipeline(model), safereflex.RigidPlant(model)
        plant.set_state(q0, np.zeros(7))
        first, tau = _run(pipe, plant, q0, 150, np.zeros(7))
        if attempt_bad:  # try to swap in a bad configuration mid-run
            bad = safereflex.RigidPipelineConfig.defaults(model)
            setattr(bad, field, value)
            with pytest.raises(ValueError, match=re.escape(message)):
                safereflex.RigidPipeline(model, bad)
        second, _ = _run(pipe, plant, q0, 300, tau)
        runs.append(np.vstack([first, second]))
    assert np.array_equal(runs[0], runs[1])


def test_bad_simulate_config_runs_nothing_and_writes_nothing(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[robot]\nbuiltin = "lwr3"\n[observer]\nK_l = 25\n')
    out = tmp_path / "out"
    assert cli.main(["simulate", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "K_l" in err
    assert not out.exists()


def test_an_integer_beyond_what_the_cpp_field_holds_is_a_config_error():
    """Found by fuzzing (atheris, tests/fuzz/corpus/atheris_config): it was a TypeError from the binding."""
    from safereflex import config

    src = '[robot]\nbuiltin = "lwr3"\n[reaction]\ndelay_ticks = 44444444444444444444\n'
    with pytest.raises(config.ConfigError, match=r"reaction.delay_ticks = 44444444444444444444: expected an integer "
                                                 r"of magnitude below 2\^31"):
        config.loads_config(src, "big.toml")


def test_a_rejected_field_is_named_as_data():
    """safereflex.ConfigError (a ValueError) carries the C++ field path and the joint: nested
    configurations put their member's name in front; a wrong size has no joint."""
    model = safereflex.models.lwr3()

    def error(check):
        with pytest.raises(safereflex.ConfigError) as e:
            check()
        assert isinstance(e.value, ValueError)
        return e.value.field, e.value.index, str(e.value)

    c = safereflex.RigidPipelineConfig.defaults(model)
    c.K_I = np.full(7, -1.0)
    assert error(lambda: safereflex.RigidPipeline(model, c))[:2] == ("K_I", 0)
    c = safereflex.RigidPipelineConfig.defaults(model)
    c.K_P = np.ones(6)
    assert error(lambda: c.validate(model))[:2] == ("K_P", None)
    c = safereflex.RigidPipelineConfig.defaults(model)
    d = c.detection
    d.r_low = np.where(np.arange(7) == 2, -1.0, d.r_low)
    c.detection = d
    field, index, msg = error(lambda: c.validate(model))
    assert (field, index) == ("detection.r_low", 2) and msg.startswith("detection.r_low[2] = -1: expected")

    s = safereflex.SimulationConfig.defaults(model)
    p = s.pipeline
    sup = p.supervisor
    sup.r_stop = 0.0
    p.supervisor = sup
    s.pipeline = p
    assert error(lambda: s.validate(model))[:2] == ("pipeline.supervisor.r_stop", None)
    e = safereflex.ElasticPipelineConfig.defaults(model)
    g = e.hold_gains
    g.D_theta = np.where(np.arange(7) == 5, -1.0, g.D_theta)
    e.hold_gains = g
    assert error(lambda: e.validate(model))[:2] == ("hold_gains.D_theta", 5)
    balloon = safereflex.ContactSpec.balloon(centre=np.zeros(3))
    balloon.radius = -0.1
    assert error(lambda: balloon.validate(model, "contacts[3]"))[:2] == ("contacts[3].radius", None)
    assert error(lambda: balloon.validate(model))[:2] == ("contact.radius", None)
