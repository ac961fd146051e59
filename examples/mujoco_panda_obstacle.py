"""The Panda runs its forearm into a soft block in MuJoCo, with safereflex's RigidPipeline as the controller.

MuJoCo simulates the arm (tests/data/robots/panda.urdf, panda_link0 to panda_link8) and a soft
block fixed in the world; safereflex.RigidPipeline ticks at 1 kHz on MuJoCo's q and qd, and its
command is held while MuJoCo integrates at 0.1 ms (RK4). The arm follows a quintic move of
joints 2, 4 and 6 (0.8 s) that lowers the forearm (a capsule on panda_link4) into the block:
at the goal the capsule would overlap the block by 5 cm. Three reactions:

  none    no reaction: detection off (thresholds 1e30 N m, effectively infinite); the PD of
          (17) keeps tracking the move and presses into the block
  reflex  the paper's (18) with K_R = 1.4 (its gain), undamped (D_reflex = 0, asked for
          explicitly: the library's default reflex is damped, D_reflex = K_D):
          REFLEX -> DISSIPATION -> STOPPED
  stop    K_R = 0: on detection the motion command is dropped (gravity compensation only, so
          the arm no longer drives into the block), then braking within the torque bounds
          (DISSIPATION, Sect. III-D) once the residual has decayed, and a hold (STOPPED)

Detection is the pipeline's default: r_low = 10 % of tau_max (8.7 N m on joints 1-4, 1.2 N m on
5-7), K_I = 25/s. A table is printed (detection time after the first contact, peak contact
force, time in contact, final distance from the block) and written with a figure (contact
force and residual over time, per reaction) and summary.json into --out.

    .venv/bin/python examples/mujoco_panda_obstacle.py --out results/mujoco_panda

Needs MuJoCo (pip install 'safereflex[mujoco]'). docs/mujoco.md.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

import safereflex
from safereflex import mujoco_plant as mp
from safereflex import outputs

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "tests" / "data" / "robots" / "panda.urdf"
BASE, TIP = "panda_link0", "panda_link8"

Q0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])   # the Panda's "ready" pose
Q1 = Q0 + np.array([0.0, 0.3, 0.0, -0.4, 0.0, 0.4, 0.0])       # forearm down and forward
MOVE_START, MOVE_TIME = 0.1, 0.8                                 # [s]
DURATION = 2.0                                                   # [s]
OMEGA = 30.0            # PD bandwidth of (17) [rad/s], critically damped, gains from M(Q0)
K_R_REFLEX = 1.4        # the paper's reflex gain

FOREARM = dict(link="panda_link4", shape="capsule", size=0.06, name="forearm",
               fromto=(-0.02, 0.08, 0.0, -0.075, 0.33, 0.0))    # elbow to wrist, radius 6 cm
BLOCK = dict(shape="box", pos=(0.1, 0.0, 0.3), size=(0.1, 0.15, 0.2), name="block")  # top at z = 0.5 m
# A padded block: MuJoCo's default time constant (20 ms, critically damped); the impedance ramps
# from 0.01 at first touch to 0.95 at 2 cm, so the force builds up over the first 2 cm.
PADDED = mp.SoftContact(solref=(0.02, 1.0), solimp=(0.01, 0.95, 0.02, 0.5, 2.0))

REACTIONS = {
    "none": "no reaction (detection off)",
    "reflex": f"reflex (18), K_R = {K_R_REFLEX}",
    "stop": "stop: K_R = 0, then braking and hold",
}
STATE_NAMES = ("normal", "reflex", "dissipation", "stopped", "fault")


def robot():
    """safereflex's model of the Panda, from the same URDF MuJoCo reads."""
    return safereflex.RobotModel.from_urdf(URDF, base_link=BASE, tip_link=TIP)


def mujoco_model(obstacle=True):
    """The MuJoCo Panda with the forearm capsule, and the block unless obstacle is False."""
    def edit(spec):
        mp.add_link_geom(spec, FOREARM["link"], FOREARM["shape"], FOREARM["size"], contact=PADDED,
                         name=FOREARM["name"], fromto=FOREARM["fromto"])
        if obstacle:
            mp.add_obstacle(spec, BLOCK["shape"], BLOCK["pos"], BLOCK["size"], contact=PADDED, name=BLOCK["name"])
    return mp.mujoco_model(URDF, edit)


def pipeline_config(model, reaction):
    """The RigidPipeline configuration of a reaction (see the module docstring)."""
    if reaction not in REACTIONS:
        raise ValueError(f"reaction {reaction!r}: expected one of {', '.join(REACTIONS)}")
    cfg = safereflex.RigidPipelineConfig.defaults(model)
    mii = np.diag(safereflex.Dynamics(model).mass_matrix(Q0))
    cfg.K_P = OMEGA**2 * mii
    cfg.K_D = 2.0 * OMEGA * mii
    cfg.K_P_hold, cfg.K_D_hold = cfg.K_P, cfg.K_D
    if reaction == "none":
        cfg.detection.r_low = np.full(model.dof, 1e30)  # must be finite: effectively off
    cfg.K_R = np.full(model.dof, K_R_REFLEX if reaction == "reflex" else 0.0)
    cfg.D_reflex = np.zeros(model.dof)  # the paper's (18), undamped (the library's default is D_reflex = K_D)
    return cfg


def run(reaction, obstacle=True, duration=DURATION, substeps=10, progress=None):
    """One closed-loop run: (Trace, metrics). metrics adds to mp.contact_metrics:
    residual_detect, the first sample at which |r_j| exceeds the reacting runs' static
    thresholds (for "none" the detection it did not act on)."""
    model = robot()
    m = mujoco_model(obstacle)
    pipe = safereflex.RigidPipeline(model, pipeline_config(model, reaction))
    ref = mp.quintic(Q0, Q1, MOVE_START, MOVE_TIME)
    trace = mp.run_pipeline(m, pipe, ref, Q0, duration, substeps=substeps,
                            distance=(FOREARM["name"], BLOCK["name"]) if obstacle else None,
                            progress=progress)
    metrics = mp.contact_metrics(trace)
    r_low = pipeline_config(model, "reflex").detection.r_low
    over = (np.abs(trace.r) > r_low).any(axis=1)
    metrics["residual_detect"] = float(trace.t[np.argmax(over)]) if over.any() else None
    metrics["isolated_link_name"] = model.link_names[metrics["isolated_link"]] if metrics["isolated_link"] >= 0 else None
    # the fastest joint from the first contact on (the reaction laws have no joint damping)
    after = trace.t >= (metrics["first_contact"] if metrics["first_contact"] is not None else np.inf)
    qd = np.abs(trace.qd[after]).max(axis=0) if after.any() else np.zeros(model.dof)
    metrics["peak_qd"], metrics["peak_qd_joint"] = float(qd.max()), int(np.argmax(qd))
    metrics["qd_max_exceeded"] = [int(j) for j in np.flatnonzero(qd > model.qd_max)]
    return trace, metrics


def _ms(x):
    return "-" if x is None else f"{1e3 * x:.1f}"


def table(results):
    """A markdown table of the metrics of each reaction."""
    lines = ["| reaction | detected after first contact [ms] | peak contact force [N] | time in contact [ms] "
             "| released at [s] | final distance [mm] | isolated link | peak joint speed [rad/s] | states |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, (_, m) in results.items():
        if m["detected"] is None and m["residual_detect"] is not None and m["first_contact"] is not None:
            detected = f"({_ms(m['residual_detect'] - m['first_contact'])}, not acted on)"
        else:
            detected = _ms(m["detection_delay"])
        released = "still pressing" if m["released"] is None else f"{m['released']:.3f}"
        states = " > ".join(STATE_NAMES[s] for s in m["states"])
        speed = f"{m['peak_qd']:.2f} (joint {m['peak_qd_joint'] + 1}{', over its limit' if m['qd_max_exceeded'] else ''})"
        lines.append(f"| {REACTIONS[name]} | {detected} | {m['peak_force']:.1f} | {1e3 * m['time_in_contact']:.1f} "
                     f"| {released} | {1e3 * m['final_distance']:.1f} | {m['isolated_link_name'] or '-'} | {speed} "
                     f"| {states} |")
    return "\n".join(lines)


def plot(results, path):
    """Contact force and residual over time, one row per reaction."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = min(m["first_contact"] for _, m in results.values() if m["first_contact"] is not None)
    lo, hi = first - 0.1, first + 0.6
    colours = {1: "tab:orange", 2: "tab:red", 3: "tab:grey"}
    fig, axes = plt.subplots(len(results), 2, figsize=(11, 2.6 * len(results)), sharex=True, squeeze=False)
    for row, (name, (tr, m)) in zip(axes, results.items()):
        ax_f, ax_r = row
        wf = (tr.t_fine >= lo) & (tr.t_fine <= hi)
        ax_f.plot(tr.t_fine[wf], tr.force_norm[wf], color="black", lw=1)
        ws = (tr.t >= lo) & (tr.t <= hi)
        for j in range(tr.r.shape[1]):
            if np.abs(tr.r[ws, j]).max() > 0.05:
                line, = ax_r.plot(tr.t[ws], tr.r[ws, j], lw=1, label=f"r{j + 1}")
                if name != "none":
                    ax_r.plot(tr.t[ws], tr.threshold[ws, j], color=line.get_color(), ls="--", lw=0.7)
        for ax in row:
            for s, c in colours.items():  # shade the supervisor states
                on = (tr.state == s) & ws
                if on.any():
                    ax.axvspan(tr.t[on][0], tr.t[on][-1], color=c, alpha=0.12, lw=0)
            if m["first_contact"] is not None:
                ax.axvline(m["first_contact"], color="tab:blue", ls=":", lw=1)
            if m["detected"] is not None:
                ax.axvline(m["detected"], color="tab:red", ls=":", lw=1)
            ax.grid(alpha=0.3)
        ax_f.set_ylabel(f"{name}\n|contact force| [N]")
        ax_r.set_ylabel("residual r [N m]")
        ax_r.legend(loc="upper right", fontsize=7, ncol=2)
    axes[0, 0].set_title("contact force on the forearm\n(dotted: first contact blue, detection red)", fontsize=9)
    axes[0, 1].set_title("residual, dashed: thresholds\n(shaded: reflex orange, dissipation red, stopped grey)", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="results/mujoco_panda", help="output folder (default: results/mujoco_panda)")
    p.add_argument("--duration", type=float, default=DURATION, help=f"simulated time [s] (default {DURATION})")
    p.add_argument("--substeps", type=int, default=10, help="MuJoCo steps per 1 ms control period (default 10)")
    args = p.parse_args(argv)
    if not args.duration > MOVE_START + MOVE_TIME:
        p.error(f"--duration {args.duration}: expected more than the move's end, {MOVE_START + MOVE_TIME} s")
    if args.substeps < 1:
        p.error(f"--substeps {args.substeps}: expected >= 1")
    out = outputs.check_folder(args.out)  # before the runs: a file in the way, a read-only folder
    out.mkdir(parents=True, exist_ok=True)
    results = {name: run(name, duration=args.duration, substeps=args.substeps, progress=f"{name:7s}")
               for name in REACTIONS}
    text = table(results)
    print(text)
    outputs.write_text(out / "table.md", text + "\n")  # each file atomically (docs/outputs.md)
    summary = {"scenario": {"urdf": str(URDF.relative_to(ROOT)), "q0": Q0.tolist(), "q1": Q1.tolist(),
                            "move": [MOVE_START, MOVE_START + MOVE_TIME], "forearm": FOREARM, "block": BLOCK,
                            "contact": {"solref": PADDED.solref, "solimp": PADDED.solimp,
                                        "friction": PADDED.friction},
                            "substeps": args.substeps, "duration": args.duration},
               "reactions": {name: m for name, (_, m) in results.items()}}
    outputs.write_json(out / "summary.json", summary)
    plot(results, out / "panda_obstacle.png")
    print(f"figure: {out / 'panda_obstacle.png'}")
    print(f"table and summary.json in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
