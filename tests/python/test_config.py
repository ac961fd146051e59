"""Configuration files (safereflex.config): the schema, its validation messages, the mapping onto
the binding objects, the effective-configuration round trip and docs/configuration.md.

- Every example in examples/configs loads; its effective configuration (every default filled
  in) written by the tiny TOML writer loads back to exactly the same values.
- Bad input is refused before anything is built, with the file, the key path, the value and
  what was expected in the message; unknown keys get the closest known key.
- The derived defaults agree with the C++ defaults they stand for, and the objects handed out
  carry the configured values (checked against the binding objects' own fields).
- Placing an obstacle by path_fraction gives the same centre as reproduce.human_config's own
  placement; the balloon example is reproduce.BALLOON.
"""

import math
import re

import numpy as np
import pytest

import safereflex
from safereflex import config as C
from safereflex import reproduce

from conftest import ROOT

EXAMPLES = sorted((ROOT / "examples" / "configs").glob("*.toml"))
LWR3_START = "[60, 31, -78, 23, 158, -15, -15]"
MINIMAL = f"""
[robot]
builtin = "lwr3"
[trajectory]
start_deg = {LWR3_START}
"""


def write(tmp_path, text, name="cfg.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def load_error(tmp_path, text, exc=C.ConfigError):
    path = write(tmp_path, text)
    with pytest.raises(exc) as e:
        C.load_config(path)
    msg = str(e.value)
    assert str(path) in msg, msg  # every message names the file
    return msg, str(path)


def test_there_are_the_required_examples():
    names = {p.name for p in EXAMPLES}
    assert {"lwr3_balloon_strategy3.toml", "lwr3_rigid_push.toml", "panda_rigid.toml"} <= names


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_loads_and_its_effective_config_round_trips(path, tmp_path):
    cfg = C.load_config(path)
    assert cfg.mode in ("elastic", "rigid")
    text = cfg.to_toml()
    again = C.load_config(write(tmp_path, text, "effective_config.toml"))
    assert again.same_as(cfg)
    assert again.to_toml().split("\n", 2)[2] == text.split("\n", 2)[2]  # the same text, but for the header
    # every key of the schema that applies is present, with a value of the right kind
    for f in C.FIELDS:
        if f.path.startswith(C.ARRAY_PREFIXES) or f.mode not in (None, cfg.mode) or f.default is C.OPTIONAL:
            continue
        value = cfg[f.path]
        if f.type == "joints":
            assert isinstance(value, tuple) and len(value) == cfg.model.dof, f.path


def test_the_examples_are_what_they_say():
    modes = {p.name: C.load_config(p).mode for p in EXAMPLES}
    assert modes["lwr3_balloon_strategy3.toml"] == "elastic"
    assert modes["lwr3_rigid_push.toml"] == modes["panda_rigid.toml"] == "rigid"
    # the balloon example is reproduce.BALLOON, the paper's calibrated balloon
    cfg = C.load_config(ROOT / "examples/configs/lwr3_balloon_strategy3.toml")
    (c,) = cfg.contacts
    centre, _, _ = reproduce.BALLOON.geometry(cfg.model)
    assert np.allclose(c["centre"], centre, atol=1e-12)
    b = reproduce.BALLOON
    assert (c["body"], c["probe_radius"], c["radius"], c["stiffness"], c["exponent"], c["damping"]) == (
        reproduce.WRIST_BODY, b.probe_radius, b.radius, b.stiffness, b.exponent, b.damping)
    assert cfg["trajectory.start_deg"] == tuple(map(float, reproduce.THETA_IN_DEG))
    assert cfg["trajectory.end_deg"] == tuple(map(float, reproduce.THETA_FIN_DEG))
    assert cfg["reaction.delay_ticks"] == reproduce.BUS_DELAY_TICKS
    # the panda example's robot is the test Panda, chain panda_link0 -> panda_link8
    panda = C.load_config(ROOT / "examples/configs/panda_rigid.toml").model
    assert panda.name == "panda" and panda.dof == 7 and not panda.has_drive


def test_docs_match_the_schema():
    text = (ROOT / "docs" / "configuration.md").read_text(encoding="utf-8")
    assert text == C.reference_markdown(), "regenerate: python -m safereflex.config docs/configuration.md"
    for f in C.FIELDS:  # and, for a reader: every key has its row
        assert f"| `{f.path.split('[].', 1)[-1]}` |" in text  # an array of tables' keys without their prefix


def test_derived_defaults_are_the_cpp_defaults(tmp_path):
    cfg = C.load_config(write(tmp_path, MINIMAL))
    model = cfg.model
    assert cfg.mode == "elastic"  # the lwr3 has drive parameters
    ref = safereflex.ElasticPipelineConfig.defaults(model, 3)
    assert np.allclose(cfg["thresholds.r_low"], ref.detection.r_low)
    assert cfg["supervisor.r_stop"] == ref.supervisor.r_stop
    assert np.allclose(cfg["reaction.K_R"], ref.K_R) and cfg["reaction.K_R"][0] == 1.4
    assert np.allclose(cfg["control.K_theta"], ref.gains.K_theta)
    assert cfg["trajectory.end_deg"] == cfg["trajectory.start_deg"]
    # strategy 4: the paper's admittance gain
    cfg4 = C.load_config(write(tmp_path, MINIMAL + "[reaction]\nstrategy = 4\n", "s4.toml"))
    assert cfg4["reaction.K_R"] == (0.05,) * 7
    # rigid: RigidPipelineConfig.defaults, r_stop a quarter of the smallest threshold after r_low is set
    rigid = C.load_config(write(tmp_path, MINIMAL + '[simulation]\nmode = "rigid"\n[thresholds]\nr_low = 2.0\n', "r.toml"))
    rref = safereflex.RigidPipelineConfig.defaults(model)
    assert np.allclose(rigid["control.K_P"], rref.K_P) and np.allclose(rigid["reaction.tau_dissipation"], model.tau_max)
    assert rigid["supervisor.r_stop"] == 0.5
    assert rref.supervisor.r_stop == 0.25 * rref.detection.r_low.min()  # the rule copied from the C++ defaults


def test_binding_objects_carry_the_configured_values(tmp_path):
    cfg = C.load_config(ROOT / "examples/configs/lwr3_balloon_strategy3.toml")
    sim = cfg.simulation_config()
    p = sim.pipeline
    assert p.strategy == 3 and p.reaction_delay_ticks == 15 and p.reference == safereflex.ReferenceKind.motor
    assert np.allclose(p.K_R, 1.4) and np.allclose(p.detection.r_low, cfg["thresholds.r_low"])
    assert sim.sensors.encoder_counts == 4096 and np.allclose(sim.sensors.torque_noise, 0.1)
    assert math.isclose(sim.cruise_speed, math.radians(100)) and sim.duration == 1.2
    assert np.allclose(sim.theta_fin, np.radians(reproduce.THETA_FIN_DEG))
    (spec,) = sim.contacts
    assert spec.kind == safereflex.ContactKind.balloon and spec.body == 5 and spec.label == "balloon"
    rigid = C.load_config(ROOT / "examples/configs/lwr3_rigid_push.toml")
    r = rigid.rigid_pipeline_config()
    assert r.dt == 1e-3 and np.allclose(r.K_P, [400, 900, 200, 300, 30, 30, 10])
    assert r.detection.model_uncertainty == 0.05 and np.allclose(r.detection.r_low, 0.05 * cfg.model.tau_max)
    with pytest.raises(ValueError, match="simulation.mode is 'rigid', not 'elastic'"):
        rigid.simulation_config()


def test_a_config_is_read_only_and_hands_out_fresh_objects():
    cfg = C.load_config(ROOT / "examples/configs/lwr3_rigid_push.toml")
    with pytest.raises(TypeError):
        cfg.values["simulation.duration"] = 5.0
    with pytest.raises(TypeError):
        cfg.contacts[0]["t0"] = 0.0
    with pytest.raises(AttributeError):
        cfg.model = None
    a = cfg.rigid_pipeline_config()
    a.K_R = np.zeros(7)
    spec = cfg.contact_specs()[0]
    spec.t0 = 0.0
    assert np.allclose(cfg.rigid_pipeline_config().K_R, 1.0) and cfg.contact_specs()[0].t0 == 0.4
    moved = cfg.with_output_dir("/tmp/elsewhere")
    assert moved["output.dir"] == "/tmp/elsewhere" and cfg["output.dir"] != "/tmp/elsewhere"


def test_path_fraction_places_the_obstacle_as_reproduce_does(tmp_path):
    """The human-arm placement of reproduce.human_config, described in a file."""
    text = f"""
[robot]
builtin = "lwr3"
[trajectory]
start_deg = {reproduce.HUMAN_FROM_DEG}
end_deg = {reproduce.HUMAN_TO_DEG}
speed_deg_s = 60
[[contacts]]
kind = "human_arm"
body = {reproduce.HUMAN_BODY}
point = [0.0, 0.0, 0.1]
radius = 0.05
probe_radius = 0.05
path_fraction = {reproduce.HUMAN_PATH_FRACTION}
"""
    cfg = C.load_config(write(tmp_path, text))
    ref = reproduce.human_config(cfg.model, 60.0, push=False).contacts[0]
    (c,) = cfg.contacts
    assert np.allclose(c["centre"], ref.centre, atol=1e-12)
    assert "path_fraction" not in c  # the effective configuration holds the centre
    # the human arm's own defaults filled in from ContactSpec.human_arm
    assert (c["mass"], c["anchor_stiffness"], c["anchor_damping"], c["stiffness"]) == (2.0, 300.0, 30.0, 4.0e4)


def test_move_time_sets_the_speed(tmp_path):
    """move_time instead of speed_deg_s: the profile (the C++ one, run by the elastic simulator) ends then."""
    text = MINIMAL + "end_deg = [60, 65, -78, 53, 158, -15, -15]\nmove_time = 0.6\nt_start = 0.05\n[simulation]\nduration = 0.8\n"
    cfg = C.load_config(write(tmp_path, text))
    assert "trajectory.move_time" not in cfg.values and 34.0 / 0.6 < cfg["trajectory.speed_deg_s"] < 100.0
    from safereflex import simulate as S

    trace = S.simulate(cfg)
    theta_d, t = np.asarray(trace["theta_d"]), np.asarray(trace["t"])
    moving = np.nonzero(np.abs(np.diff(theta_d[:, 1])) > 0)[0]
    assert abs(t[moving[0]] - 0.05) < 1e-3 and abs(t[moving[-1] + 1] - 0.65) < 1e-3
    msg, _ = load_error(tmp_path, text.replace("move_time = 0.6", "move_time = 0.1"))
    assert "trajectory.move_time = 0.1: expected a number >= 0.487201 [s]" in msg
    msg, _ = load_error(tmp_path, text.replace("move_time", "speed_deg_s = 5\nmove_time"))
    assert "trajectory.speed_deg_s and trajectory.move_time are both given" in msg


def test_unknown_keys_are_refused_with_the_closest_known_key(tmp_path):
    msg, path = load_error(tmp_path, MINIMAL + "[observer]\nK_l = 25\n")
    assert msg == f"unknown key 'observer.K_l' in {path}; did you mean 'observer.K_I'?"
    msg, path = load_error(tmp_path, MINIMAL + "[thresholds]\nK_I = 25\n")  # right key, wrong table
    assert msg == f"unknown key 'thresholds.K_I' in {path}; did you mean 'observer.K_I'?"
    msg, _ = load_error(tmp_path, MINIMAL + "[observr]\nK_I = 25\n")
    assert msg.endswith("unknown key 'observr' in " + _ + "; did you mean 'observer'?")
    msg, _ = load_error(tmp_path, MINIMAL + '[[contacts]]\nkind = "push"\nbody = 3\nforse = [0, 0, 1]\n')
    assert "unknown key 'contacts[0].forse'" in msg and "did you mean 'contacts[0].force'?" in msg
    msg, _ = load_error(tmp_path, MINIMAL + "[output]\nzzz = 1\n")
    assert "unknown key 'output.zzz'" in msg and "known keys in [output]: dir, plot, traces" in msg


@pytest.mark.parametrize("extra, expected", [
    ("[thresholds]\nmin_samples = \"3\"\n", "thresholds.min_samples = '3': expected an integer >= 1"),
    ("[thresholds]\nmin_samples = 2.5\n", "thresholds.min_samples = 2.5: expected an integer >= 1"),
    ("[simulation]\nduration = true\n", "simulation.duration = true: expected a number > 0 [s]"),
    ("[thresholds]\nr_low = [1, 2, 3]\n", "thresholds.r_low = [1, 2, 3]: expected a number or a list of 7 numbers "
                                          "(one per joint of 'lwr3'), got 3 values"),
    ("[thresholds]\nr_low = [9, 9, 4, -2, 1, 1, 1]\n", "thresholds.r_low[3] = -2: expected a number > 0 [N m]"),
    ("[thresholds]\nrelease_fraction = 1.5\n", "thresholds.release_fraction = 1.5: expected a number in (0, 1]"),
    ("[thresholds]\nmodel_uncertainty = 1.0\n", "thresholds.model_uncertainty = 1.0: expected a number in [0, 1)"),
    ("[thresholds]\nk_qd = nan\n", "thresholds.k_qd = nan: expected a number >= 0 [N m s/rad]"),
    ("[reaction]\nstrategy = 7\n", "reaction.strategy = 7: expected one of 0, 1, 2, 3, 4"),
    ("[simulation]\nmode = \"flexible\"\n", "simulation.mode = 'flexible': expected one of 'elastic', 'rigid'"),
    ("[simulation]\nrate_hz = 500.0\n", "simulation.rate_hz applies to simulation.mode = 'rigid' only"),
    ("[robot.friction]\nviscous = 0.1\n", "robot.friction.viscous applies to simulation.mode = 'rigid' only"),
    ("[observer]\nK_I = {a = 1}\n", "observer.K_I = a table: expected a number or a list of 7 numbers"),
    ("[supervisor]\nr_stop = 100\n", "supervisor.r_stop = 100.0: expected a number below every detection threshold"),
    ("[[contacts]]\nkind = \"balloon\"\nbody = 9\ncentre = [0, 0, 0]\n",
     "contacts[0].body = 9: expected a body index 0 .. 6 (0-based) or a link name of 'lwr3'"),
    ("[[contacts]]\nkind = \"balloon\"\nbody = \"lwr3_link6\"\ncentre = [0, 0, 0]\n", "did you mean 'lwr3_link_6'?"),
    ("[[contacts]]\nkind = \"balloon\"\nbody = 5\n", "contacts[0]: expected exactly one of 'centre'"),
    ("[[contacts]]\nkind = \"balloon\"\nbody = 5\ncentre = [0, 0]\n",
     "contacts[0].centre = [0, 0]: expected a list of 3 numbers, got 2 values"),
    ("[[contacts]]\nkind = \"balloon\"\nbody = 5\ncentre = [0, 0, 0]\nforce = [1, 0, 0]\n",
     "contacts[0].force does not apply to kind 'balloon' (only to 'push')"),
    ("[[contacts]]\nkind = \"push\"\nbody = 5\nforce = [1, 0, 0]\nt0 = 0.5\n", "missing key 'contacts[0].t1'"),
])
def test_bad_values_name_the_key_the_value_and_what_was_expected(tmp_path, extra, expected):
    msg, path = load_error(tmp_path, MINIMAL + extra)
    assert msg.startswith(path + ": ") and expected in msg, msg


def test_top_level_structure(tmp_path):
    msg, _ = load_error(tmp_path, "thresholds = 3\n" + MINIMAL)
    assert "thresholds = 3: expected a table ([thresholds] section)" in msg
    msg, _ = load_error(tmp_path, "contacts = 1\n" + MINIMAL)
    assert "contacts = 1: expected an array of tables ([[contacts]] sections)" in msg
    msg, path = load_error(tmp_path, MINIMAL + "contacts = []\n")  # inside [trajectory]
    assert msg == f"unknown key 'trajectory.contacts' in {path}; did you mean '[[contacts]]'?"


def test_model_dependent_checks(tmp_path):
    msg, _ = load_error(tmp_path, MINIMAL.replace(LWR3_START, "[60, 31, -78, 23, 200, -15, -15]"))
    assert "trajectory.start_deg[4] = 200.0: expected within the limits of joint 'lwr3_joint_5'" in msg
    # (the rigid simulation takes balloons and human arms too: the same file loads)
    rigid_balloon = C.loads_config(MINIMAL.replace("[trajectory]", "[simulation]\nmode = \"rigid\"\n[[contacts]]\n"
                                                   "kind = \"balloon\"\nbody = 5\ncentre = [0, 0, 0]\n[trajectory]"))
    (balloon,) = rigid_balloon.rigid_simulation_config().contacts
    assert str(balloon.kind).endswith("balloon") and balloon.body == 5
    panda = f'[robot]\nurdf = "{ROOT}/tests/data/robots/panda.urdf"\nbase = "panda_link0"\ntip = "panda_link8"\n'
    msg, _ = load_error(tmp_path, panda + "[simulation]\nmode = \"elastic\"\n[trajectory]\nstart_deg = [0, 0, 0, -90, 0, 90, 0]\n")
    assert "simulation.mode = 'elastic': model 'panda' has no drive parameters" in msg
    msg, _ = load_error(tmp_path, panda.replace("panda_link8", "panda_hand") + "[trajectory]\nstart_deg = [0, 0, 0, -90, 0, 90, 0]\n")
    assert "robot: " in msg and "no link 'panda_hand'" in msg  # the URDF loader's message, behind the file name


def test_missing_and_conflicting_keys(tmp_path):
    msg, _ = load_error(tmp_path, '[robot]\nbuiltin = "lwr3"\n')
    assert "missing key 'trajectory.start_deg' (a list of 7 numbers (one per joint of 'lwr3') [deg])" in msg
    msg, _ = load_error(tmp_path, "[trajectory]\nstart_deg = [0]\n")
    assert "missing key 'robot.builtin' or 'robot.urdf'" in msg
    msg, _ = load_error(tmp_path, '[robot]\nurdf = "x.urdf"\nbuiltin = "lwr3"\n')
    assert "robot.builtin and robot.urdf are both given" in msg
    msg, _ = load_error(tmp_path, '[robot]\nurdf = "nope.urdf"\nbase = "a"\ntip = "b"\n')
    assert re.search(r"robot.urdf = 'nope.urdf': file not found \(looked for .*/nope.urdf\)", msg), msg
    msg, _ = load_error(tmp_path, '[robot]\nbuiltin = "lwr4"\n')
    assert "robot.builtin = 'lwr4': expected one of 'planar_2r', 'elbow_3r', 'lwr3'" in msg
    msg, _ = load_error(tmp_path, MINIMAL + "[simulation]\nduration = = 3\n")
    assert "TOML error" in msg
    with pytest.raises(FileNotFoundError, match="nothere.toml: configuration file not found"):
        C.load_config(tmp_path / "nothere.toml")


def test_cpp_checks_run_at_load_and_name_the_file(tmp_path):
    # B_theta above the motor inertia: only ElasticGains.check knows
    msg, _ = load_error(tmp_path, MINIMAL + "[control]\nB_theta = 5.0\n")
    assert "ElasticGains: joint 'lwr3_joint_1' (index 0): B_theta = 5 kg m^2 must be below the motor inertia" in msg
    msg, _ = load_error(tmp_path, MINIMAL + '[[contacts]]\nkind = "push"\nbody = 3\nforce = [0, 0, 1]\nt0 = 0.5\nt1 = 0.4\n')
    assert "contacts[0].t0, t1 = 0.5, 0.4 s: expected finite with t0 < t1" in msg
    rigid = MINIMAL + '[simulation]\nmode = "rigid"\n[[contacts]]\nkind = "push"\nbody = 3\nforce = [0, 0, 1]\nt0 = 0.5\nt1 = 0.6\nramp = 0.2\n'
    msg, _ = load_error(tmp_path, rigid)
    assert "contacts[0]." in msg and "ramp" in msg


def test_toml_writer_round_trips_awkward_values():
    data = {"a": {"x": math.inf, "y": -0.0, "z": 1e-300, "s": 'quote " and \\ and ünï', "b": False, "n": 3,
                  "v": [1.5, 2.0], "sub": {"k": 1}},
            "contacts": [{"kind": "push"}, {"kind": "balloon", "p": [0.1, 0.2, 0.3]}]}
    back = C._toml.loads(C.dumps_toml(data))
    assert back == data
    with pytest.raises(ValueError, match="nan"):
        C.dumps_toml({"a": {"x": math.nan}})


def test_the_documented_contact_defaults_are_the_factory_defaults(tmp_path):
    """The docs state the ContactSpec factories' defaults (derived text); the loaded values must agree."""
    text = MINIMAL + "end_deg = [60, 65, -78, 53, 158, -15, -15]\n" + "".join(
        f'[[contacts]]\nkind = "{k}"\nbody = 5\n' + ('force = [0, 0, 1]\nt0 = 0.1\nt1 = 0.5\n' if k == "push"
                                                    else "path_fraction = 0.5\n") for k in C.KINDS)
    cfg = C.load_config(write(tmp_path, text))
    checked = 0
    for c in cfg.contacts:
        for key, value in c.items():
            f = C.BY_PATH[C.CONTACT_PREFIX + key]
            if f.default is not C.DERIVED or not re.search(r"\d", f.derived):
                continue
            per_kind = dict(re.findall(r"(balloon|human_arm) ([0-9.e+-]+)", f.derived))
            documented = float(per_kind[c["kind"]] if per_kind else f.derived)
            assert value == documented, (c["kind"], key, value, f.derived)
            checked += 1
    assert checked == 5 + 8 + 1


def test_the_example_in_the_docs_loads():
    block = re.search(r"\n\n((?:    .*\n)+)", C.DOC_INTRO).group(1)
    cfg = C.loads_config("\n".join(line[4:] for line in block.splitlines()), "docs example")
    assert cfg.mode == "elastic" and cfg.contacts[0]["kind"] == "balloon"


def test_fault_settings_reach_the_pipeline_and_elastic_gaps_are_refused():
    """[input], control.tau_rate_max and reaction.D_reflex (docs/faults.md) map onto the binding objects."""
    from safereflex import config

    rigid = config.loads_config('[robot]\nbuiltin = "lwr3"\n[simulation]\nmode = "rigid"\n'
                                '[input]\nmax_speed_factor = inf\nmax_deadline_misses = 5\n'
                                '[control]\ntau_rate_max = 500.0\n[reaction]\nD_reflex = 3.0\n'
                                '[trajectory]\nstart_deg = [0, 30, 0, -60, 0, 30, 0]\n', "r.toml")
    p = rigid.rigid_pipeline_config()
    assert np.all(p.tau_rate_max == 500.0) and np.all(p.D_reflex == 3.0)
    assert p.input.max_speed_factor == np.inf and p.input.max_deadline_misses == 5
    with pytest.raises(config.ConfigError, match=r"e.toml: input.max_sample_gap = 2: expected 1 for elastic joints"):
        config.loads_config('[robot]\nbuiltin = "lwr3"\n[input]\nmax_sample_gap = 2\n'
                            '[trajectory]\nstart_deg = [0, 30, 0, -60, 0, 30, 0]\n', "e.toml")


def test_the_rigid_reflex_is_damped_by_default_and_the_papers_law_on_request():
    """reaction.D_reflex defaults to the C++ default, K_D (the damped reflex), following a
    configured control.K_D; 0 asks for the paper's (18); the effective configuration says which."""
    from safereflex import config

    base = ('[robot]\nbuiltin = "lwr3"\n[simulation]\nmode = "rigid"\n'
            '[trajectory]\nstart_deg = [0, 30, 0, -60, 0, 30, 0]\n')
    p = config.loads_config(base, "r.toml").rigid_pipeline_config()
    ref = safereflex.RigidPipelineConfig.defaults(safereflex.models.lwr3())
    assert np.array_equal(p.D_reflex, ref.K_D) and np.array_equal(ref.D_reflex, ref.K_D)
    tuned = config.loads_config(base + '[control]\nK_D = [9, 8, 7, 6, 5, 4, 3]\n', "r.toml")
    assert np.array_equal(tuned.rigid_pipeline_config().D_reflex, [9, 8, 7, 6, 5, 4, 3])
    assert tuned["reaction.D_reflex"] == (9, 8, 7, 6, 5, 4, 3)  # the effective value, filled in
    paper = config.loads_config(base + '[reaction]\nD_reflex = 0\n', "r.toml").rigid_pipeline_config()
    assert not paper.D_reflex.any()


def test_errors_of_the_cpp_checks_carry_the_key_they_come_from(tmp_path):
    """The C++ checks report a field path (safereflex.ConfigError.field); the loader maps it onto the
    key, so .field is the key whatever the message says, and the joint comes as .index."""
    B = [float(b) for b in C.load_config(write(tmp_path, MINIMAL)).model.B]
    B_theta = [0.5 * b for b in B]
    B_theta[4] = 2.0 * B[4]  # only joint 5 above the motor inertia: only ElasticGains.check knows
    path = write(tmp_path, MINIMAL + f"[control]\nB_theta = {B_theta}\n")
    with pytest.raises(safereflex.ConfigError) as e:
        C.load_config(path)
    assert isinstance(e.value, C.ConfigError) and isinstance(e.value, ValueError)
    assert (e.value.field, e.value.index) == ("control.B_theta", 4)
    assert "joint 'lwr3_joint_5' (index 4): B_theta = " in str(e.value)
    assert str(e.value).endswith("(from the key control.B_theta)")

    def error(text):
        with pytest.raises(C.ConfigError) as e:
            C.loads_config(text, "f.toml")
        return e.value

    push = '[[contacts]]\nkind = "push"\nbody = 3\nforce = [0, 0, 1]\nt0 = 0.5\nt1 = 0.4\n'
    e = error(MINIMAL + push)
    assert (e.field, e.index) == ("contacts[0].t1", None) and "(from the key" not in str(e)  # the path is the key
    rigid = MINIMAL + '[simulation]\nmode = "rigid"\n' + push.replace("t1 = 0.4", "t1 = 0.6\nramp = 0.2") * 2
    e = error(rigid.replace("ramp = 0.2", "ramp = 0.01", 1))  # the second contact's ramp is too long
    assert e.field == "contacts[1].ramp" and str(e).startswith("f.toml: contacts[1].ramp = 0.2 s: expected")
    e = error(MINIMAL + "[input]\nmax_sample_gap = 2\n")
    assert (e.field, e.index) == ("input.max_sample_gap", None)
    # an error the schema finds before any C++ check has no field
    e = error(MINIMAL + "[observer]\nK_I = -1\n")
    assert e.field is None and "observer.K_I" in str(e)


def test_the_effective_config_writes_inf_as_toml_inf_and_reads_it_back(tmp_path):
    """tomli_w writes float('inf') as TOML's inf (thresholds.r_norm and control.tau_rate_max are off by default)."""
    cfg = C.load_config(write(tmp_path, MINIMAL))
    text = cfg.to_toml()
    assert "\nr_norm = inf\n" in text
    again = C.load_config(write(tmp_path, text, "effective_config.toml"))
    assert again["thresholds.r_norm"] == math.inf and again["control.tau_rate_max"] == (math.inf,) * 7
    assert again.same_as(cfg)


def test_the_cartesian_collision_level_reaches_the_pipeline_and_bad_axes_name_the_key(tmp_path):
    """[guidance] force_collision / moment_collision / tool_point: into GuidanceConfig as given (inf: that axis off),
    absent: no Cartesian level (empty vectors, as the C++ default)."""
    rigid = MINIMAL + '[simulation]\nmode = "rigid"\n'
    cfg = C.load_config(write(tmp_path, rigid + "[guidance]\nforce_collision = [inf, 45, inf]\ntool_point = [0, 0, 0.1]\n"))
    g = cfg.rigid_pipeline_config().guidance
    assert np.array_equal(g.force_collision, [math.inf, 45.0, math.inf]) and g.moment_collision.size == 0
    assert np.array_equal(g.tool_point, [0.0, 0.0, 0.1])
    again = C.loads_config(cfg.to_toml(), str(tmp_path / "effective.toml"))  # the effective config round trips
    assert again["guidance.force_collision"] == (math.inf, 45.0, math.inf) and "guidance.moment_collision" not in again.values
    plain = C.load_config(write(tmp_path, rigid, "plain.toml")).rigid_pipeline_config().guidance
    assert plain.force_collision.size == 0 and plain.moment_collision.size == 0
    msg, _ = load_error(tmp_path, rigid + "[guidance]\nmoment_collision = [5, -1, 5]\n")
    assert "guidance.moment_collision[1] = -1" in msg and "> 0" in msg, msg
    msg, _ = load_error(tmp_path, rigid + "[guidance]\nforce_collision = [5, 5]\n")
    assert "guidance.force_collision = [5, 5]: expected a list of 3 numbers, got 2 values" in msg, msg
