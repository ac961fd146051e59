"""Declared contacts in configuration files: the [[declared]] tables (detection/declared_contact.hpp).

- Two tables load and reach the pipeline's `declared`, rigid and elastic, with the configured
  values (the cone in radians, the direction as given: the pipeline normalizes it when it
  declares the contact); a link name gives its body index; the defaults are the C++ ones.
- Every bad value names its key (declared[i].key), the value and what was expected; more tables
  than the pipeline's slots are refused, naming the count; an error of the C++ checks
  ("declared[1].cone") comes back as the key ("declared[1].cone_deg").
- The effective configuration (to_toml) and a pickled Config (safereflex tune's workers) keep them.
- In closed loop (rigid lwr3, the C++ test's task): a 40 N press on the flange inside its
  declaration is a declared contact, not a collision, and the arm never leaves NORMAL; the same
  file without the declaration reacts to it.
"""

import io
import math
import pickle

import numpy as np
import pytest

import safereflex
from safereflex import config as C
from safereflex import simulate as S

BASE = """
[robot]
builtin = "lwr3"
[trajectory]
start_deg = [60, 31, -78, 23, 158, -15, -15]
"""
RIGID = BASE + '[simulation]\nmode = "rigid"\n'
TWO = """
[[declared]]
link = 6
direction = [0, 2, 0]
cone_deg = 30
force_max = 80
t_begin = 0.5
t_end = 4
[[declared]]
link = "lwr3_link_4"
point = [0, 0, 0.1]
direction = [0, 0, -1]
fit_tolerance = 0.2
"""
ONE = "[[declared]]\nlink = 6\ndirection = [0, 1, 0]\n"


def load(text, source="d.toml"):
    return C.loads_config(text, source)


def error(text):
    with pytest.raises(C.ConfigError) as e:
        load(text)
    assert "d.toml" in str(e.value), str(e.value)  # every message names the file
    return e.value


def check_two(declared):
    a, b = declared
    assert a.link == 6 and np.array_equal(a.point, [0, 0, 0]) and np.array_equal(a.direction, [0, 2, 0])
    assert a.cone == math.radians(30) and a.force_max == 80 and (a.t_begin, a.t_end) == (0.5, 4.0)
    assert a.fit_tolerance == 0.1
    assert b.link == 3 and np.array_equal(b.point, [0, 0, 0.1]) and np.array_equal(b.direction, [0, 0, -1])
    assert b.cone == math.pi and b.force_max == math.inf and (b.t_begin, b.t_end) == (0.0, math.inf)
    assert b.fit_tolerance == 0.2


def test_declared_tables_reach_both_pipelines():
    rigid = load(RIGID + TWO)
    a, b = rigid.declared
    assert dict(a) == {"link": 6, "point": (0.0, 0.0, 0.0), "direction": (0.0, 2.0, 0.0), "cone_deg": 30.0,
                       "force_max": 80.0, "t_begin": 0.5, "t_end": 4.0, "fit_tolerance": 0.1}
    assert b["link"] == 3 and b["cone_deg"] == 180.0  # a link name: its body index; the default cone: any direction
    check_two(rigid.rigid_pipeline_config().declared)
    check_two(rigid.rigid_simulation_config().pipeline.declared)
    check_two(rigid.declared_contacts())
    elastic = load(BASE + TWO)
    assert elastic.mode == "elastic"
    check_two(elastic.simulation_config().pipeline.declared)
    # without tables: none declared
    assert load(RIGID).declared == () and load(RIGID).rigid_pipeline_config().declared == []
    # the defaults are the C++ ones (DeclaredContact's member initializers)
    d, ref = load(RIGID + ONE).declared_contacts()[0], safereflex.DeclaredContact()
    for attr in ("cone", "force_max", "t_begin", "t_end", "fit_tolerance"):
        assert getattr(d, attr) == getattr(ref, attr), attr
    assert np.array_equal(d.point, ref.point)


def test_the_config_hands_out_fresh_objects_and_stays_read_only():
    cfg = load(RIGID + TWO)
    with pytest.raises(TypeError):
        cfg.declared[0]["cone_deg"] = 10.0
    p = cfg.rigid_pipeline_config()
    d = p.declared[0]
    d.cone = 0.1
    p.declared = [d]
    assert cfg.rigid_pipeline_config().declared[0].cone == math.radians(30)
    assert cfg.with_values({"simulation.duration": 3.0}).declared == cfg.declared


@pytest.mark.parametrize("table, expected", [
    ("link = 7\ndirection = [0, 1, 0]", "declared[0].link = 7: expected a body index 0 .. 6 (0-based) or a link "
                                        "name of 'lwr3'"),
    ('link = "lwr3_link6"\ndirection = [0, 1, 0]', "did you mean 'lwr3_link_6'?"),
    ("direction = [0, 1, 0]", "missing key 'declared[0].link' (a body index (integer, 0-based) or a link name)"),
    ("link = 6", "missing key 'declared[0].direction' (a list of 3 numbers)"),
    ("link = 6\ndirection = [0, 1]", "declared[0].direction = [0, 1]: expected a list of 3 numbers, got 2 values"),
    ("link = 6\ndirection = [0, 0, 0]", "declared[0].direction = [0.0, 0.0, 0.0]: expected a direction: 3 numbers, "
                                        "not all 0"),
    ("link = 6\ndirection = [0, nan, 1]", "declared[0].direction[1] = nan: expected a number"),
    ("link = 6\ndirection = [0, 1, 0]\npoint = 0.1", "declared[0].point = 0.1: expected a list of 3 numbers"),
    ("link = 6\ndirection = [0, 1, 0]\ncone_deg = 0", "declared[0].cone_deg = 0: expected a number in (0, 180] [deg]"),
    ("link = 6\ndirection = [0, 1, 0]\ncone_deg = 190", "declared[0].cone_deg = 190: expected a number in (0, 180] [deg]"),
    ("link = 6\ndirection = [0, 1, 0]\ncone_deg = inf", "declared[0].cone_deg = inf: expected a number in (0, 180] [deg]"),
    ("link = 6\ndirection = [0, 1, 0]\nforce_max = 0", "declared[0].force_max = 0: expected a number > 0 or inf [N]"),
    ("link = 6\ndirection = [0, 1, 0]\nforce_max = -inf", "declared[0].force_max = -inf: expected a number > 0 or inf [N]"),
    ("link = 6\ndirection = [0, 1, 0]\nt_begin = -1", "declared[0].t_begin = -1: expected a number >= 0 [s]"),
    ("link = 6\ndirection = [0, 1, 0]\nt_begin = 1.0\nt_end = 0.5",
     "declared[0].t_end = 0.5: expected a time after declared[0].t_begin = 1 [s]"),
    ("link = 6\ndirection = [0, 1, 0]\nt_end = 0", "declared[0].t_end = 0: expected a number > 0 or inf [s]"),
    ("link = 6\ndirection = [0, 1, 0]\nfit_tolerance = 0", "declared[0].fit_tolerance = 0: expected a number in (0, 1]"),
    ("link = 6\ndirection = [0, 1, 0]\nfit_tolerance = 1.5", "declared[0].fit_tolerance = 1.5: expected a number in (0, 1]"),
    ("link = 6\ndirection = [0, 1, 0]\ncone = 0.5", "unknown key 'declared[0].cone' in d.toml; did you mean "
                                                    "'declared[0].cone_deg'?"),
    ("link = 6\ndirection = [0, 1, 0]\n[declared.x]\ny = 1", "unknown key 'declared[0].x' in d.toml"),
])
def test_bad_values_name_the_key_the_value_and_what_was_expected(table, expected):
    e = error(RIGID + "[[declared]]\n" + table + "\n")
    assert expected in str(e), str(e)


def test_the_table_at_fault_is_named_and_the_structure_is_checked():
    e = error(RIGID + ONE + ONE.replace("link = 6", "link = 6\ncone_deg = -5"))
    assert "declared[1].cone_deg = -5: expected a number in (0, 180] [deg]" in str(e)
    e = error(RIGID + "declared = 1\n")  # inside [simulation]
    assert "unknown key 'simulation.declared' in d.toml; did you mean '[[declared]]'?" in str(e)
    e = error("declared = 1\n" + RIGID)
    assert "declared = 1: expected an array of tables ([[declared]] sections)" in str(e)


def test_more_tables_than_the_pipeline_holds_are_refused():
    assert C.MAX_DECLARED == 4
    four = load(RIGID + ONE * 4)
    assert len(four.rigid_pipeline_config().declared) == 4
    e = error(RIGID + ONE * 5)
    assert str(e) == "d.toml: 5 [[declared]] tables: expected at most 4 (the declared-contact slots of a pipeline)"
    # the number is the C++ one (kMaxDeclaredContacts)
    p = four.rigid_pipeline_config()
    p.declared = four.declared_contacts() * 2
    with pytest.raises(safereflex.ConfigError, match="at most 4"):
        p.validate(four.model)


def test_errors_of_the_cpp_checks_name_the_key():
    """The C++ checks report DeclaredContact's fields ("declared[1].cone", rad); the loader maps
    them onto the keys ("declared[1].cone_deg", deg), as for the other sections."""
    assert C._cpp_key("declared[1].cone") == "declared[1].cone_deg"
    assert C._cpp_key("pipeline.declared[0].t_end") == "declared[0].t_end"
    assert C._cpp_key("declared[2].force_max") == "declared[2].force_max"

    def rigid(cfg, declared):
        p = cfg.rigid_pipeline_config()
        p.declared = declared
        p.validate(cfg.model)  # fields relative to the pipeline: "declared[1].cone"

    def elastic(cfg, declared):
        sim = cfg.simulation_config()
        p = sim.pipeline
        p.declared = declared
        sim.pipeline = p
        sim.validate(cfg.model)  # "pipeline.declared[1].cone"

    for text, validate in ((RIGID + TWO, rigid), (BASE + TWO, elastic)):
        cfg = load(text)
        bad = cfg.declared_contacts()
        bad[1].cone = 0.0
        with pytest.raises(safereflex.ConfigError) as cpp:
            validate(cfg, bad)
        e = C._cpp_error("d.toml", cpp.value)
        assert e.field == "declared[1].cone_deg", (cpp.value.field, e.field)
        assert str(e).startswith("d.toml: ") and str(e).endswith("(from the key declared[1].cone_deg)"), str(e)


def test_the_effective_configuration_and_a_pickled_config_keep_the_declared_contacts(tmp_path):
    for text in (RIGID + TWO, BASE + TWO + '[[contacts]]\nkind = "push"\nbody = 6\nforce = [0, 40, 0]\nt0 = 0.5\n'
                                           't1 = 1.0\n'):
        cfg = load(text)
        effective = cfg.to_toml()
        assert effective.count("[[declared]]") == 2
        path = tmp_path / "effective_config.toml"
        path.write_text(effective)
        again = C.load_config(path)
        assert again.same_as(cfg) and again.declared == cfg.declared
        assert again.to_toml().split("\n", 2)[2] == effective.split("\n", 2)[2]
        assert [dict(d) for d in C.load_config(path).declared] == [dict(d) for d in cfg.declared]
        back = pickle.loads(pickle.dumps(cfg))
        assert back.same_as(cfg) and [dict(d) for d in back.declared] == [dict(d) for d in cfg.declared]
    # same_as sees a difference in the declared contacts only
    assert not load(RIGID + TWO).same_as(load(RIGID + TWO.replace("cone_deg = 30", "cone_deg = 31")))


def test_a_declaration_never_active_in_the_run_is_warned():
    with pytest.warns(C.ConfigWarning, match=r"declared\[0\].t_begin = 5 s is not before the end of the run "
                                             r"\(simulation.duration = 2 s\): the declaration is never active"):
        load(RIGID + ONE + "t_begin = 5\n")


PRESS = """
[robot]
builtin = "lwr3"
[simulation]
mode = "rigid"
duration = 4.0
[control]                        # the C++ test's PD gains for the paper's balloon motion
K_P = [400, 900, 200, 300, 30, 30, 10]
K_D = [40, 60, 15, 20, 2, 2, 0.6]
[trajectory]
start_deg = [60, 31, -78, 23, 158, -15, -15]
end_deg = [60, 65, -78, 53, 158, -15, -15]
speed_deg_s = 10
[[contacts]]
kind = "push"
body = 6                         # the flange
force = [0, 40, 0]
t0 = 1.0
t1 = 2.5
ramp = 0.4
"""
DECLARED_PRESS = """
[[declared]]
link = 6
direction = [0, 1, 0]
cone_deg = 30
force_max = 80
t_begin = 0.5
t_end = 4
"""


def run(text):
    cfg = load(text)
    trace = S.simulate(cfg)
    summary = S.summarize(cfg, trace)
    causes = [e["cause"] for e in summary["events"]]
    states = {trace["state_names"][i] for i in np.unique(trace["state"])}
    print(f"events {causes}, states {sorted(states)}, final {summary['final_state']}")
    return causes, states, summary


def test_a_declared_press_keeps_the_arm_in_normal():
    """tests/cpp/test_declared_contact.cpp's ADeclaredPressKeepsTheTaskGoing, from a configuration file."""
    text = PRESS + DECLARED_PRESS
    causes, states, summary = run(text)
    assert "declared_contact" in causes and "collision" not in causes
    assert states == {"normal"} and summary["final_state"] == "normal"
    assert summary["contact_class"]["kind"] == "intended"
    (d,) = summary["declared_contacts"]
    assert d["isolated_link"]["index"] <= 6 and 1.0 < d["t_s"] < 2.5
    printed = io.StringIO()
    S.print_summary(summary, printed)
    assert "declared contacts" in printed.getvalue() and "expected: the task went on" in printed.getvalue()
    # without the declaration the same press is detected as a collision
    causes, states, _ = run(PRESS)
    assert "collision" in causes and "declared_contact" not in causes and states != {"normal"}
