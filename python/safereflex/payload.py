"""Estimate the payload on the tip link from a log: `safereflex payload LOG (--robot NAME |
--urdf FILE --base B --tip T) [--method still|motion] [--out DIR]`.

The load is what the model lacks at the flange (a gripper, a tool, a grasped object): its mass,
centre of mass and, from motion, its inertia (safereflex.estimate_payload; docs/models.md#your-own-arm).
  --method still    (default) the poses where the arm holds still: tau - g(q) is the load's weight
  --method motion   every sample: the momentum residual is linear in the load's parameters
It prints the estimate with its standard deviations and the residual floor with and without the
load, and writes into the output folder (--out, default results/payload/<log name>):
  payload.json   mass [kg], com [m] and inertia [kg m^2] (tip link frame), their standard
                 deviations, the method and the floors: `safereflex replay LOG ... --payload
                 payload.json` and `model.with_payload(**...)` take it
  payload.png    the residual norm over the log without and with the load
  manifest.json  what this run wrote and whether it completed (docs/outputs.md)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from . import _core
from . import outputs as _outputs
from . import replay as _replay

FILES = ("payload.json", "payload.png")


def add_arguments(p):
    _replay.add_log_arguments(p)
    _replay.add_model_arguments(p)
    e = p.add_argument_group("estimate")
    e.add_argument("--method", default="still", choices=("still", "motion"),
                   help="still poses (default) or every sample of a motion (gives the inertia when it shows)")
    e.add_argument("--torque", default="sampled", choices=("sampled", "held"),
                   help="tau[k] measured at t_k (default) or held over [t_k, t_k+1)")
    e.add_argument("--K-I", dest="K_I", type=float, default=_core.defaults.RESIDUAL_GAIN,
                   help="residual gain [1/s] (method motion, and the floors; default %(default)g)")
    e.add_argument("--still-speed", type=float, default=0.01,
                   help="method still: every |qd_j| at most this [rad/s] (default %(default)g)")
    e.add_argument("--settle", type=float, default=0.05,
                   help="method still: a pose is used from this long after it began [s] (default %(default)g)")
    p.add_argument("--out", help="output folder (default results/payload/<log name>)")
    p.add_argument("--no-plot", action="store_true", help="skip payload.png")


def _plain(x):
    return None if x is None else np.asarray(x, dtype=float).tolist() if np.ndim(x) else float(x)


def run(args) -> int:
    model, source = _replay.load_model(args)
    out = _outputs.check_folder(args.out if args.out else Path("results") / "payload" / (Path(args.log).stem or "log"))
    print(f"safereflex payload: {args.log}", file=sys.stderr)
    log = _replay.match_joints(_replay.read_log(args), model)
    if log.q is None or log.qd is None or log.tau is None:
        raise ValueError(f"{log.source}: the estimate needs q, qd and tau (a rigid log); it has {', '.join(log.channels)}")
    est = _core.estimate_payload(model, log.q, log.qd, log.tau, t=log.t, torque=args.torque, method=args.method,
                                 K_I=args.K_I, still_speed=args.still_speed, settle=args.settle)
    inertia = est["inertia"]
    loaded = model.with_payload(est["mass"], est["com"], inertia)
    residual = {name: _core.momentum_residual(m, log.q, log.qd, log.tau, t=log.t, K_I=args.K_I, torque=args.torque)
                for name, m in (("without", model), ("with", loaded))}
    floor = {name: np.abs(r).max(axis=0) for name, r in residual.items()}
    rms = {name: np.sqrt(np.mean(r ** 2, axis=0)) for name, r in residual.items()}
    used = f"{est['poses']} still poses, {est['samples']} samples" if args.method == "still" else \
        f"{est['samples']} samples of motion"
    print(f"log: {log.samples} samples over {log.t[-1] - log.t[0]:.3f} s; method {args.method} ({used})")
    print(f"mass   {est['mass']:.4f} ± {est['mass_std']:.4f} kg")
    print("com    [" + ", ".join(f"{c:.4f}" for c in est["com"]) + "] ± [" +
          ", ".join(f"{c:.4f}" for c in est["com_std"]) + "] m (tip link frame)")
    if inertia is None:
        print("inertia  not estimated (" + ("the still method does not see it" if args.method == "still" else
                                          "the motion does not identify it") + "): a point mass")
    else:
        print("inertia  diag [" + ", ".join(f"{x:.5f}" for x in np.diag(inertia)) + "] kg m^2 (about the com), "
              "largest std " + f"{np.max(est['inertia_std']):.5f}")
    print("residual floor max |r| per joint [N m], without -> with the load: " +
          ", ".join(f"{a:.2f}->{b:.2f}" for a, b in zip(floor["without"], floor["with"])))
    summary = {
        "log": str(Path(args.log).resolve()), "model": source, "method": args.method, "torque": args.torque,
        "K_I": args.K_I, "mass": float(est["mass"]), "com": _plain(est["com"]), "inertia": _plain(inertia),
        "mass_std": float(est["mass_std"]), "com_std": _plain(est["com_std"]), "inertia_std": _plain(est["inertia_std"]),
        "poses": est["poses"], "samples": int(est["samples"]), "rms_unexplained": float(est["rms"]),
        "residual_floor": {k: v.tolist() for k, v in floor.items()},
        "residual_rms": {k: v.tolist() for k, v in rms.items()},
    }
    with _outputs.ResultFolder(out, "payload", FILES):
        _outputs.write_json(out / "payload.json", summary)
        if not args.no_plot:
            plot(out / "payload.png", log.t, residual, est)
    print(f"\noutput: {out}\nreplay with it: safereflex replay {args.log} "
          + (f"--robot {args.robot}" if args.robot else f"--urdf {args.urdf} --base {args.base} --tip {args.tip}")
          + f" --payload {out / 'payload.json'}")
    return 0


def plot(path, t, residual, est) -> None:
    """The residual norm over the log, without and with the estimated load."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.6))
    for name, colour in (("without", "tab:red"), ("with", "tab:blue")):
        ax.plot(t - t[0], np.linalg.norm(residual[name], axis=1), color=colour, lw=0.9,
                label=f"{name} the load")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("||r|| [N m]")
    ax.set_title(f"payload {est['mass']:.3f} ± {est['mass_std']:.3f} kg: the residual without and with it")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
