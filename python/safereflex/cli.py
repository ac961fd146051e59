"""The `safereflex` command line.

    safereflex reproduce [--out DIR] [--quick] [--calibrate]
                                     the paper's experiments on the built-in arm (the main job)
    safereflex demo                  the built-in DLR-III-like arm: model and dynamics summary
    safereflex model URDF --base B --tip T [--drive FILE]
                                     validate a robot description and print its chain
    safereflex simulate CONFIG       a simulation described by a TOML file
    safereflex replay LOG            the residual, sigma and detected events of a recorded log
    safereflex tune CONFIG           Monte Carlo threshold tuning
    safereflex tune-classifier LABELS.csv --robot NAME
                                     fit the contact classifier from labelled logs
    safereflex bench [--python]      binding call costs, batch residual throughput vs NumPy + Pinocchio
                                     (C++: bash benches/run.sh)

Exit codes: 0 ok, 2 bad input (named in a one-line message), 3 `tune` completed but its runs do
not demonstrate the target, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 1 internal error.
A closed stdout (`safereflex replay LOG | head -1`) is not an error: the printing stops, the work
and the files are completed. Result files are written atomically (docs/outputs.md).
"""

import argparse
import math
import sys
import warnings

import numpy as np

from . import Dynamics, __version__, defaults, models, progress, text

# The paper's balloon experiment postures (SPEC.md section 3), degrees.
THETA_IN_DEG = list(defaults.BALLOON_THETA_IN_DEG)
THETA_FIN_DEG = list(defaults.BALLOON_THETA_FIN_DEG)


def _fmt(x, digits=3):
    return "inf" if math.isinf(x) else f"{x:.{digits}f}"


def print_model(model, out=None):
    """A table of the chain: joint (1-based, as in the paper), its name and type, the link it moves,
    mass, limits, and drive parameters when present; each column as wide as its content. Revolute
    joints in deg, deg/s and N m; prismatic joints in m, m/s and N (the units column says which)."""
    out = out or sys.stdout
    head = ["joint", "name", "type", "link", "mass [kg]", "q_min", "q_max", "qd_max", "tau_max", "units"]
    if model.has_drive:
        head += ["gear", "B [kg m^2]", "K [N m/rad]", "D [N m s/rad]"]
    rows = []
    for i in range(model.dof):
        revolute = model.joint_types[i] == "revolute"
        scale = math.degrees if revolute else (lambda x: x)
        digits = 1 if revolute else 3
        row = [text.joint_number(i), model.joint_names[i], model.joint_types[i], model.link_names[i],
               f"{model.masses[i]:.3f}", _fmt(scale(model.q_min[i]), digits), _fmt(scale(model.q_max[i]), digits),
               _fmt(scale(model.qd_max[i]), digits), _fmt(model.tau_max[i], 1),
               "deg, deg/s, N m" if revolute else "m, m/s, N"]
        if model.has_drive:
            row += [f"{model.gear_ratio[i]:.0f}", f"{model.B[i]:.3f}", f"{model.K[i]:.0f}", f"{model.D[i]:.2f}"]
        rows.append(row)
    print(f"model '{model.name}': {model.dof} joints, gravity {np.array2string(model.gravity)} m/s^2", file=out)
    print(text.table(head, rows, align="<<<<" + ">" * (len(head) - 4), indent=""), file=out)
    print(f"moving mass {model.masses.sum():.3f} kg", file=out)


def cmd_demo(args):
    model = models.lwr3()
    print_model(model)
    dyn = Dynamics(model)
    print("\ngravity torque g(q) [N m] at the paper's balloon postures:")
    for name, deg in (("theta_in ", THETA_IN_DEG), ("theta_fin", THETA_FIN_DEG)):
        g = dyn.gravity(np.radians(deg))
        print(f"  {name}  " + " ".join(f"{x:8.3f}" for x in g))
    q, qd = np.radians(THETA_IN_DEG), np.radians([0, 100, 0, 100, 0, 0, 0])
    t = dyn.observer_terms(q, qd)
    print(f"\nat theta_in moving joints 2 and 4 at 100 deg/s: T = {t['T']:.3f} J, "
          f"p = {np.array2string(t['p'], precision=3)} N m s")
    return 0


def cmd_model(args):
    model = models.from_urdf(args.urdf, base_link=args.base, tip_link=args.tip, drive_file=args.drive)
    print_model(model)
    return 0


def cmd_reproduce(args):
    from . import outputs, reproduce

    out = outputs.check_folder(args.out)  # before the calibration and the runs
    print(f"safereflex reproduce: the paper's balloon and human-arm experiments on the built-in lwr3 -> {out}")
    balloon = None
    if args.calibrate:
        print("calibrating the balloon placement (strategy 0, slow, target 35 N m at joint 4):")
        balloon = reproduce.calibrate_balloon()
        print(f"  -> path_fraction {balloon.path_fraction:.4f}")
    rows, human, checks = reproduce.run_all(out, quick=args.quick, balloon=balloon)
    print()
    reproduce.print_summary(rows, checks)
    print(f"\nreport, figures, summary.json, traces and config written to {out}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="safereflex", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"safereflex {__version__}")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines on stderr (they are never drawn when stderr is not a terminal)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="the paper's experiments (balloon at two speeds x strategies 0-4, human arm)",
                       description="Simulate the paper's experiments on the built-in DLR-III-like arm and write "
                                   "report.md, figures, summary.json, traces (NPZ) and config.json into --out.")
    r.add_argument("--out", default="results/reproduce", help="output folder (default: results/reproduce)")
    r.add_argument("--quick", action="store_true", help="ideal sensors, balloon only (as the tests run it)")
    r.add_argument("--calibrate", action="store_true", help="re-run the balloon calibration first")
    r.set_defaults(func=cmd_reproduce)
    sub.add_parser("demo", help="summary of the built-in DLR-III-like arm").set_defaults(func=cmd_demo)
    m = sub.add_parser("model", help="validate a URDF chain and print it")
    m.add_argument("urdf", help="path to the URDF file")
    m.add_argument("--base", required=True, help="base link of the chain")
    m.add_argument("--tip", required=True, help="tip link of the chain")
    m.add_argument("--drive", default=None, help="drive-parameter TOML (optional)")
    m.set_defaults(func=cmd_model)
    for name, help_text in _PLUGGED.items():
        _plug(sub, name, help_text)
    return p


# Subcommands that live in their own module safereflex.<name>, each with
# add_arguments(parser) and run(args) -> exit code; a module not present yet is not offered.
_PLUGGED = {
    "simulate": "run a simulation described by a TOML configuration",
    "replay": "replay a recorded joint log: residual, sigma, detected events, floor report",
    "tune": "Monte Carlo threshold tuning: false alarms against detection delay",
    "fit": "fit inertial parameters, friction and torque offsets to a no-contact log; write URDF + drive file",
    "payload": "estimate the payload on the tip link from a log (still poses or motion); write payload.json",
    "tune-classifier": "fit the contact classifier's parameters from labelled logs (held-out accuracy, delay)",
    "bench": "loop-latency and throughput benchmarks",
}
_MODULE = {"tune-classifier": "classifier_fit"}  # a subcommand whose module is not named after it


def _plug(sub, name, help_text):
    import importlib

    module_name = _MODULE.get(name, name)
    try:
        module = importlib.import_module(f".{module_name}", __package__)
    except ModuleNotFoundError as e:
        if e.name == f"{__package__}.{module_name}":
            return
        raise
    doc = (module.__doc__ or help_text).strip()
    parser = sub.add_parser(name, help=help_text, description=doc,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    module.add_arguments(parser)
    parser.set_defaults(func=module.run)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the command unwinds as for Ctrl-C (workers
    stopped, temporary files removed, the result folder's manifest marked interrupted)."""


def _on_sigterm(signum, frame):
    raise Terminated()


class _Stdout:
    """sys.stdout that turns a closed pipe (`| head`) into silence: output after the reader left
    goes nowhere, the command goes on to write its files."""

    def __init__(self, stream):
        self.stream, self.closed_pipe = stream, False

    def write(self, text):
        if not self.closed_pipe:
            try:
                return self.stream.write(text)
            except BrokenPipeError:
                self._close()
        return len(text)

    def flush(self):
        if not self.closed_pipe:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._close()

    def _close(self):
        self.closed_pipe = True
        try:  # the interpreter flushes fd 1 at exit: point it at /dev/null, not at the broken pipe
            import os

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self.stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name):
        return getattr(self.stream, name)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """A warning as the command line prints it: one line on stderr, no source location."""
    print(f"safereflex: warning: {message}", file=sys.stderr)


def main(argv=None):
    """Exit codes: 0 ok, 2 bad input (argparse errors too), 3 tune's target not demonstrated,
    130 interrupted, 143 SIGTERM, 1 internal error (module docstring)."""
    args = build_parser().parse_args(argv)
    import signal
    import threading

    if args.quiet:
        progress.set_enabled(False)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    stdout, sys.stdout = sys.stdout, _Stdout(sys.stdout)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return args.func(args)
    except (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as e:
        progress.end_line()
        print(f"safereflex: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        progress.end_line()
        print("safereflex: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        progress.end_line()
        print("safereflex: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except Exception as e:  # noqa: BLE001 - the contract is exit code 1 with the cause printed
        import traceback

        progress.end_line()
        traceback.print_exc()
        print(f"safereflex: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    finally:
        sys.stdout = stdout
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
