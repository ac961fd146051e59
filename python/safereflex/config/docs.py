"""The reference documentation docs/configuration.md, generated from the schema
(`python -m safereflex.config docs/configuration.md`)."""

from __future__ import annotations

import sys
from pathlib import Path

from .schema import ARRAYS, DERIVED, FIELDS, Field, MAX_DECLARED, OPTIONAL, REQUIRED, SECTIONS, _show


# ---- the reference documentation -----------------------------------------------------------------

def _default_text(f: Field) -> str:
    if f.default is REQUIRED:
        return "**required**"
    if f.default is OPTIONAL:
        return "–"
    if f.default is DERIVED:
        return f"({f.derived})"
    return "`" + _show(f.default) + "`"


DOC_INTRO = """# Configuration files (`safereflex simulate CONFIG`)

A simulation is described by one TOML file. `safereflex simulate CONFIG [--out DIR]` validates it
completely, runs it and writes traces (`traces.npz`), `summary.json`, a figure (`simulation.png`)
and the effective configuration (`effective_config.toml`, every default filled in; it loads back
to the same configuration). Examples: [examples/configs/](../examples/configs/). The output
folder is checked before the run, each file is written atomically and `manifest.json` says what
the run wrote ([outputs.md](outputs.md)).

    [robot]
    builtin = "lwr3"
    [trajectory]
    start_deg = [60, 31, -78, 23, 158, -15, -15]   # the paper's balloon motion
    end_deg = [60, 65, -78, 53, 158, -15, -15]
    speed_deg_s = 100
    [[contacts]]
    kind = "balloon"
    body = 5
    path_fraction = 0.69

Rules:
- Every key below, nothing else: an unknown key is refused with the closest known key suggested
  (`unknown key 'observer.K_l' in cfg.toml; did you mean 'observer.K_I'?`).
- Errors name the file, the key path, the value and what was expected, e.g.
  `cfg.toml: thresholds.r_low[3] = -2.0: expected a number > 0 [N m]`. Nothing runs before the
  whole file is valid (the C++ checks of the pipeline, sensors and contacts included).
- *joints*: one number for every joint, or a list with one number per joint (length = the model's
  number of joints). *posture*: a list with one number per joint. *vec3*: 3 numbers. Integers are
  accepted for numbers; `inf` only where said.
- Keys marked *elastic* or *rigid* belong to that `simulation.mode` only; given in the other mode
  they are refused. Contact keys apply to the kinds listed.
- Paths (`robot.urdf`, `robot.drive`) are relative to the configuration file's folder;
  `output.dir` is relative to the current directory.
- Defaults in parentheses are derived; the effective configuration shows the values they took.
- The same file drives `safereflex tune CONFIG` (Monte Carlo threshold tuning, its `[tune]`
  table; [docs/tuning.md](tuning.md)).
- Units are SI except the trajectory: postures in degrees (a prismatic joint's entries in
  metres, `safereflex.models.posture_units`), speed and acceleration in deg/s, deg/s^2. Body
  indices and list positions are 0-based (the file is a programming interface): body *i* is the
  link moved by joint *i + 1* (`model.link_names[i]`), and `thresholds.r_low[3]` in a message is
  joint 4. What the commands print numbers the joints from 1
  ([notation.md](notation.md#joint-numbering)).
- A file valid key by key but meaningless as a whole is refused too, naming the key: a run that
  records fewer than 2 samples (`simulation.rate_hz`, `simulation.record_every`), a
  `thresholds.min_samples` longer than the run, what would start after the end of the run (a
  push's `t0`, `trajectory.t_start`, a sphere's `path_fraction` the probe reaches only after
  `simulation.duration`, a `reaction.delay_ticks` or `sensors.delay_ticks` longer than the run),
  and two settings of one thing (`thresholds.r_low` with `r_low_fraction`, `speed_deg_s` with
  `move_time`, `centre` with `path_fraction`). A part that is merely ignored is a
  `safereflex.config.ConfigWarning`, printed as `safereflex: warning: ...`: a push that ends after
  the run (cut off), a declared contact whose window begins after the run, `reaction.K_R` under a
  strategy without a reflex, `tune.payload_offset` without a payload, `tune.noise_scale` without
  sensor noise, `tune.speed_deg_s` for a trajectory that does not move.

This page is generated from the schema in `python/safereflex/config/schema.py`
(`python -m safereflex.config docs/configuration.md`); a test checks that it matches.
"""

SECTION_DOCS = {
    "robot": "The arm: a built-in model, or a URDF chain (with an optional drive-parameter file).",
    "simulation": "How the run is simulated.",
    "observer": "The collision residual (r rigid (13), r_EJ elastic (22)) and the energy signal.",
    "thresholds": "Collision detection: r_th,j = r_low,j + LP(eps/(1-eps) |tau_j| + k_qd,j |qd_j| + k_qdd,j |qdd_d,j|).",
    "supervisor": "The operation states of the paper's Fig. 1.",
    "input": "Plausibility and timing checks of every tick (supervisor/input_monitor.hpp): a failed one is a FAULT in "
             "the same tick; docs/faults.md says what each fault does.",
    "classification": "Collision or intended contact (detection/contact_classifier.hpp): who does the work, and whether "
                      "the force falls when the reflex backs the arm off (docs/classification.md).",
    "localization": "Where the contact is and with what force (detection/contact_tracker.hpp): while a contact is "
                    "flagged the pipeline localises it on the collision geometry of the URDF's <collision> elements "
                    "(docs/localization.md); on by default when the model has collision geometry.",
    "guidance": "The collision level, and the reaction to an intended contact (control/guidance.hpp): the arm yields to "
                "it with bounded speed (GUIDED), goes back to its task when it is released, and gets the reflex the "
                "moment the contact crosses the collision level or stops looking intended (docs/classification.md).",
    "reaction": "What the arm does after a detection (elastic: strategies 0-4; rigid: the reflex (18), then braking).",
    "control": "Gains of the control law in normal operation (elastic: (23)-(24); rigid: PD (17)).",
    "trajectory": "The commanded motion.",
    "sensors": "Simulated measurement errors (elastic: motor encoders and joint torque sensors; rigid: q and qd).",
    "contacts": "Any number of `[[contacts]]` tables, point contacts on the links (SPEC (9), (10)).",
    "declared": f"Up to {MAX_DECLARED} `[[declared]]` tables, the contacts the task expects (a tool pressing on a "
                "surface; cpp/include/safereflex/detection/declared_contact.hpp): in its time window, a contact "
                "explained by a force at its point, within its cone and bound, is intended and the arm stays in "
                "NORMAL; any other contact, or this one beyond its bound, is a collision. Both modes (the "
                "pipeline's `declared`).",
    "payloads": "Any number of `[[payloads]]` tables, in time order: loads the arm picks up, puts down or changes "
                "during the run (a grasp, a tool change; sim/simulation.hpp). From the first tick at or after `t` the "
                "plant carries the load on its tip link and, when `announced`, the pipeline is told in the same tick "
                "(its set_payload, logged as a `payload` event): its residual, thresholds and reactions then use "
                "the loaded model. An unannounced load is one the pipeline does not know of. A table at t = 0 is "
                "the load from the start. Both modes.",
    "output": "What is written into the output folder.",
    "tune": "Monte Carlo threshold tuning (`safereflex tune CONFIG`, [docs/tuning.md](tuning.md)): the run "
            "variations, the target and its confidence. `safereflex simulate` ignores this table. The "
            "`[[contacts]]` are the probe whose detection delay is measured.",
}


def reference_markdown() -> str:
    lines = [DOC_INTRO]
    for section in SECTIONS:
        fields = [f for f in FIELDS if f.path.split(".", 1)[0].removesuffix("[]") == section]
        lines += [f"## [{f'[{section}]' if section in ARRAYS else section}]", "", SECTION_DOCS[section], "",
                  "| key | type | unit | default | allowed | applies to | meaning |", "|---|---|---|---|---|---|---|"]
        for f in fields:
            allowed = (", ".join(f"`{_show(c)}`" for c in f.choices) if f.choices else
                       (f.check.text + (" or inf" if f.allow_inf else "") if f.check else ""))
            applies = f.mode or (", ".join(f.kinds) if f.kinds else "all")
            key = f.path.replace(f"{section}[].", "")
            lines.append(f"| `{key}` | {f.type} | {f.unit or '–'} | {_default_text(f)} | {allowed or '–'} | "
                         f"{applies} | {f.doc} |")
        lines.append("")
    return "\n".join(lines)


def _main(argv):
    if len(argv) != 1:
        print("usage: python -m safereflex.config OUT.md   (writes the configuration reference)", file=sys.stderr)
        return 2
    Path(argv[0]).write_text(reference_markdown(), encoding="utf-8")
    return 0
