"""The command line itself: every subcommand has a useful --help, `model` and `demo` print what
they promise, and the exit codes are 0 ok, 2 bad input (argparse errors included), with a
message naming what is wrong. (Each subcommand's work is tested in its own file:
test_reproduce, test_cli_simulate, test_replay, test_tune, test_bench_cli.)"""

import subprocess
import sys

import pytest

import safereflex
from conftest import REAL_ROBOTS
from safereflex import cli

SUBCOMMANDS = ["reproduce", "demo", "model", "simulate", "replay", "tune", "bench"]


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_every_subcommand_has_a_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([name, "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert f"safereflex {name}" in text and len(text.splitlines()) >= 3


def test_top_level_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    assert all(name in text for name in SUBCOMMANDS)


def test_model_prints_chain_masses_limits_and_drive(capsys):
    path, base, tip = REAL_ROBOTS["panda"]
    assert cli.main(["model", str(path), "--base", base, "--tip", tip]) == 0
    out = capsys.readouterr().out
    model = safereflex.RobotModel.from_urdf(path, base_link=base, tip_link=tip)
    assert "model 'panda': 7 joints" in out
    assert all(name in out for name in model.joint_names)
    assert f"moving mass {model.masses.sum():.3f} kg" in out
    lwr3 = safereflex.models.MODEL_DIR
    assert cli.main(["model", str(lwr3 / "lwr3.urdf"), "--base", "lwr3_base", "--tip", "lwr3_flange",
                     "--drive", str(lwr3 / "lwr3.drive.toml")]) == 0
    out = capsys.readouterr().out
    assert "gear" in out and "K [N m/rad]" in out


@pytest.mark.parametrize("argv, message", [
    (["model", "no_such.urdf", "--base", "a", "--tip", "b"], "no_such.urdf"),
    (["model", str(REAL_ROBOTS["panda"][0]), "--base", "panda_link0", "--tip", "nope"], "has no link 'nope'"),
])
def test_model_bad_input_exits_2_with_the_cause(argv, message, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("safereflex: error:") and message in err


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["model", "x.urdf"])  # --base and --tip missing
    assert e.value.code == 2
    assert "--base" in capsys.readouterr().err


def test_demo_prints_the_builtin_arm(capsys):
    assert cli.main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "model 'lwr3': 7 joints" in out and "gravity torque g(q)" in out


def test_python_dash_m_is_the_same_command():
    r = subprocess.run([sys.executable, "-m", "safereflex", "model", "missing.urdf", "--base", "a", "--tip", "b"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "missing.urdf" in r.stderr
