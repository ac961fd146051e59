"""Where the contacts were: the arm drawn at each localised contact, with the estimated point and
force (and, in simulation, the true ones). Used by `safereflex replay` and `safereflex simulate`
(contacts.png); docs/localization.md.

The arm is drawn as the chain of its link frame origins, with the contact link's candidate surface
points (RobotModel.surface) as a light cloud, in the world frame of the model's base. Forces are
drawn as arrows ending at the point they act on (a push on the arm), scaled so the largest is
a quarter of the arm's reach."""

from __future__ import annotations

import numpy as np

from . import _core
from . import outputs as _outputs

MAX_PANELS = 6  # contacts drawn in one figure (the first ones)


def link_frame(model, q, link) -> tuple[np.ndarray, np.ndarray]:
    """The URDF frame of a link at q: rotation (3, 3) and origin (3,), world [m]."""
    o = np.asarray(_core.point_position(model, q, link, np.zeros(3)))
    R = np.column_stack([np.asarray(_core.point_position(model, q, link, e)) - o for e in np.eye(3)])
    return R, o


def arm_points(model, q) -> np.ndarray:
    """The base origin and every link frame origin at q, (n + 1, 3) [m]."""
    return np.vstack([np.zeros(3)] + [link_frame(model, q, i)[1] for i in range(model.dof)])


def plot_contacts(model, items, q, path, title, max_panels: int = MAX_PANELS):
    """One panel per contact (the first max_panels): items is a list of (estimate, sample, truth),
    estimate having .contact_link, .point_world (3,) [m], .force (3,) [N] (a replay Event), sample
    the index into q (N, n) of the configuration to draw, truth None or (point_world (3,), force
    (3,)) the true contact. Written atomically to path (safereflex.outputs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = items[:max_panels]
    cols = min(3, len(shown))
    rows = -(-len(shown) // cols)
    fig = plt.figure(figsize=(4.2 * cols, 4.0 * rows + 0.6))
    for k, (est, sample, truth) in enumerate(shown):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        qk = np.asarray(q[sample], float)
        chain = arm_points(model, qk)
        reach = max(float(np.max(np.linalg.norm(chain - chain[0], axis=1))), 0.1)
        forces = [np.asarray(est.force)] + ([] if truth is None else [np.asarray(truth[1])])
        scale = 0.25 * reach / max(max(float(np.linalg.norm(f)) for f in forces), 1e-9)
        ax.plot(*chain.T, "-o", color="0.3", lw=2.5, ms=3, label="arm (link frames)")
        link = int(est.contact_link)
        R, o = link_frame(model, qk, link)
        cloud = np.asarray(model.surface(link)["points"]) @ R.T + o
        if len(cloud):
            ax.scatter(*cloud.T, s=1, color="0.6", alpha=0.3)

        def arrow(p, f, colour, label):
            p, f = np.asarray(p, float), np.asarray(f, float) * scale
            ax.quiver(*(p - f), *f, color=colour, lw=1.5, arrow_length_ratio=0.2)
            ax.scatter(*p, s=25, color=colour, label=label, depthshade=False)

        arrow(est.point_world, est.force, "C3", f"estimate (|F| {np.linalg.norm(est.force):.1f} N)")
        text = f"link {link + 1}"
        if truth is not None:
            arrow(truth[0], truth[1], "C2", f"true (|F| {np.linalg.norm(truth[1]):.1f} N)")
            text += f", {1000 * np.linalg.norm(np.asarray(est.point_world) - truth[0]):.1f} mm from the true point"
        lo, hi = chain.min(axis=0) - 0.1, chain.max(axis=0) + 0.1
        centre, half = (lo + hi) / 2, max(hi - lo) / 2
        for set_lim, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
            set_lim(c - half, c + half)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.set_zlabel("z [m]", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_title(f"contact {k + 1}: {text}" + (" (ambiguous)" if getattr(est, "contact_ambiguous", False) else ""),
                     fontsize=8)
        ax.legend(fontsize=6, loc="upper left")
    more = f" (the first {len(shown)} of {len(items)})" if len(items) > len(shown) else ""
    fig.suptitle(f"{title}: where the contacts were{more}\narrows: the force on the arm, ending at its point",
                 fontsize=9)
    fig.tight_layout()
    _outputs.save_figure(fig, path, dpi=110)
    plt.close(fig)
