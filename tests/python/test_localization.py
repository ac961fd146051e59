"""Contact localisation (safereflex.localize_contact, docs/localization.md).

Exact data (a known force at a known surface point, r = J_p^T F from point_jacobian) checks the
binding against an independent numpy computation; MuJoCo's contact data (localization_eval.py,
the Panda with its own collision envelope as contact geoms) is the independent truth in the loop.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import safereflex

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[2]
PANDA = ROOT / "tests" / "data" / "robots" / "panda.urdf"


@pytest.fixture(scope="module")
def panda():
    return safereflex.RobotModel.from_urdf(PANDA, base_link="panda_link0", tip_link="panda_link8")


def rotation(model, q, link):
    o = safereflex.point_position(model, q, link, np.zeros(3))
    return np.column_stack([safereflex.point_position(model, q, link, e) - o for e in np.eye(3)])


def contact(model, rng, link, spacing=0.007):
    """q, r, the true point and the force of a push at a random point of the link's surface."""
    S = model.with_surface_spacing(spacing).surface(link)  # off the 2 cm grid the localiser searches
    k = rng.integers(len(S["points"]))
    p, n = S["points"][k], S["normals"][k]
    q = np.clip(rng.uniform(-1, 1, model.dof), 0.9 * model.q_min, 0.9 * model.q_max)
    nw = rotation(model, q, link) @ n
    t = rng.normal(size=3)
    t -= (t @ nw) * nw
    F = 20.0 * (-nw + 0.2 * t / np.linalg.norm(t))
    r = safereflex.point_jacobian(model, q, link, p)[3:].T @ F
    return q, r, p, F


def test_the_surface_is_sampled_on_the_collision_geometry(panda):
    for i in range(panda.dof):
        shapes, S = panda.collision(i), panda.surface(i)
        assert shapes, f"link {i} has no collision shape"
        assert S["points"].shape == S["normals"].shape and S["points"].shape[1] == 3
        assert np.allclose(np.linalg.norm(S["normals"], axis=1), 1.0)
        # a sphere's or cylinder's point lies at its radius from the centre / axis
        for k in range(0, len(S["points"]), 7):
            c = shapes[S["shape"][k]]
            x = c["rotation"].T @ (S["points"][k] - c["position"])
            if c["kind"] == "sphere":
                assert np.linalg.norm(x) == pytest.approx(c["size"][0], abs=1e-12)
            elif c["kind"] == "cylinder":
                on_side = abs(np.hypot(x[0], x[1]) - c["size"][0]) < 1e-12
                on_cap = abs(abs(x[2]) - c["size"][1] / 2) < 1e-12
                assert on_side or on_cap
    assert len(panda.with_surface_spacing(0.01).surface(5)["points"]) > 3 * len(panda.surface(5)["points"])
    with pytest.raises(ValueError, match="spacing"):
        panda.with_surface_spacing(0.0)


def test_one_sample_finds_a_wrist_contact_to_a_millimetre(panda):
    rng = np.random.default_rng(1)
    errors, force_errors = [], []
    for link in (5, 6):
        for _ in range(10):
            q, r, p, F = contact(panda, rng, link)
            est = safereflex.localize_contact(panda, q, r, link=link)
            errors.append(np.linalg.norm(est["point"][0] - p))
            force_errors.append(np.linalg.norm(est["force"][0] - F) / np.linalg.norm(F))
            # the world point is the link point moved by the link's pose
            assert np.allclose(est["point_world"][0], safereflex.point_position(panda, q, link, est["point"][0]),
                               atol=1e-12)
            # and the reported residual is |r - J_p^T F| at the answer
            J = safereflex.point_jacobian(panda, q, link, est["point"][0])[3:]
            assert est["residual"][0] == pytest.approx(np.linalg.norm(r - J.T @ est["force"][0]), abs=1e-9)
    assert np.percentile(errors, 90) < 1e-3, np.round(errors, 5)
    assert np.percentile(force_errors, 90) < 1e-3


def test_isolation_finds_the_link_and_a_sample_without_contact_is_nan(panda):
    rng = np.random.default_rng(2)
    q, r, p, F = contact(panda, rng, 6)
    Q = np.vstack([q, q, q])
    Rm = np.vstack([r, np.zeros(7), r])
    est = safereflex.localize_contact(panda, Q, Rm, threshold=0.003 * panda.tau_max)
    assert list(est["link"]) == [6, -1, 6]
    assert np.isnan(est["point"][1]).all() and np.isnan(est["force"][1]).all() and np.isnan(est["residual"][1])
    assert np.linalg.norm(est["point"][0] - p) < 1e-3
    # a link by name, and one (n,) sample
    one = safereflex.localize_contact(panda, q, r, link="panda_link7")
    assert one["point"].shape == (1, 3) and np.allclose(one["point"], est["point"][:1])


def test_a_persistent_proximal_contact_is_narrowed_down_over_time(panda):
    """Link 4 of the Panda (4 joints): one sample leaves a family of points; 40 samples along a
    motion, with the force changing a little, narrow it down (on a 1 cm grid; the window refines
    the point between the grid points)."""
    rng = np.random.default_rng(3)
    fine = panda.with_surface_spacing(0.01)
    single, temporal = [], []
    for _ in range(10):
        S = panda.with_surface_spacing(0.007).surface(3)
        k = rng.integers(len(S["points"]))
        p, n = S["points"][k], S["normals"][k]
        q0 = np.clip(rng.uniform(-1, 1, 7), 0.9 * panda.q_min, 0.9 * panda.q_max)
        dq = rng.uniform(-0.5, 0.5, 7)
        Q = np.array([q0 + dq * s for s in np.linspace(0, 1, 40)])
        Rm = []
        for q in Q:
            nw = rotation(panda, q, 3) @ n
            t = rng.normal(size=3)
            t -= (t @ nw) * nw
            Rm.append(safereflex.point_jacobian(panda, q, 3, p)[3:].T @ (20.0 * (-nw + 0.1 * t / np.linalg.norm(t))))
        Rm = np.array(Rm)
        one = safereflex.localize_contact(fine, Q[:1], Rm[:1], link=3)
        acc = safereflex.localize_contact(fine, Q, Rm, link=3, temporal=True)
        single.append(np.linalg.norm(one["point"][0] - p))
        temporal.append(np.linalg.norm(acc["point"][-1] - p))
    assert np.median(temporal) < 0.5 * np.median(single), (np.round(single, 3), np.round(temporal, 3))
    assert np.median(temporal) < 0.03, (np.round(single, 3), np.round(temporal, 3))


def test_two_contacts_are_told_from_one_where_the_distal_one_has_joints_to_spare(panda):
    """Issue 15's stretch goal, its reachable part: one point does not explain the residual of two
    contacts. A contact on link 7 (7 joints: 7 equations, 5 unknowns) fits to 1e-9 of |r|; with a
    second contact on link 3, 4 or 5 added, the best single point leaves over 1 % of |r| (exact
    data, one sample each; docs/localization.md, "Two contacts")."""
    rng = np.random.default_rng(7)
    th = np.full(7, 1e-6)
    one, two = [], []
    for k in range(60):
        q, r, _, _ = contact(panda, rng, 6)
        one.append(safereflex.localize_contact(panda, q, r, threshold=th)["relative_residual"][0])
        other = 2 + k % 3
        S = panda.with_surface_spacing(0.007).surface(other)
        j = rng.integers(len(S["points"]))
        nw = rotation(panda, q, other) @ S["normals"][j]
        r2 = r + safereflex.point_jacobian(panda, q, other, S["points"][j])[3:].T @ (-20.0 * nw)
        two.append(safereflex.localize_contact(panda, q, r2, threshold=th)["relative_residual"][0])
    one, two = np.array(one), np.array(two)
    print(f"relative residual: one contact median {np.median(one):.1e}, two contacts median {np.median(two):.1e}, "
          f"{np.mean(two > 1e-2):.0%} over 1e-2")
    assert np.mean(one < 1e-9) >= 0.9, np.round(one, 4)
    assert np.mean(two > 1e-2) >= 0.9, np.round(two, 4)


def test_bad_options_are_refused_naming_them(panda):
    q, r = np.zeros(7), np.ones(7)
    with pytest.raises(ValueError, match="threshold"):
        safereflex.localize_contact(panda, q, r, threshold=-1.0)
    with pytest.raises(ValueError, match="residual_noise"):
        safereflex.localize_contact(panda, q, r, residual_noise=np.zeros(7))
    with pytest.raises(ValueError, match="friction_coefficient"):
        safereflex.localize_contact(panda, q, r, friction_coefficient=-0.1)
    with pytest.raises(ValueError, match="r: expected shape"):
        safereflex.localize_contact(panda, np.zeros((3, 7)), np.zeros((2, 7)))


def test_the_mujoco_model_keeps_the_urdf_collision_geometry_only_when_asked():
    pytest.importorskip("mujoco")
    from safereflex import mujoco_plant as mp
    bare = mp.mujoco_model(PANDA)
    full = mp.mujoco_model(PANDA, collision=True)
    assert bare.ngeom == 0
    assert full.ngeom >= 20
    # the arm's geoms touch obstacles only (add_geom's "arm" role)
    assert set(full.geom_contype) == {1} and set(full.geom_conaffinity) == {0}


@pytest.fixture(scope="module")
def mujoco_rows():
    pytest.importorskip("mujoco")
    import localization_eval as le
    return le.evaluate(per_link=4, noise=False, progress=False)


def test_mujoco_the_set_is_the_runs_whose_own_joint_carries_the_force(mujoco_rows):
    """The set keeps 4 runs of each kind per link whose own joint carries its isolation level in
    MuJoCo's contact force (J_p^T f from MuJoCo's contact data); the runs left out stay in the
    list, marked."""
    import localization_eval as le
    kept = [r for r in mujoco_rows if r["in_set"]]
    assert len(kept) == 4 * 2 * 6
    for link in range(2, 8):
        for kind in le.KINDS:
            assert sum(r["link"] == link and r["kind"] == kind for r in kept) == 4
    for r in mujoco_rows:
        assert r["in_set"] == r.get("observable", True), r["name"]
    assert len({r["name"] for r in mujoco_rows}) == len(mujoco_rows)
    # issue 15: the correct link in at least 95 % of the set's runs
    assert sum(r.get("correct_link", False) for r in kept) >= 0.95 * len(kept)


def test_mujoco_pushes_and_impacts_on_the_wrist_are_found_to_a_centimetre(mujoco_rows):
    """Links 5-7 of the Panda, MuJoCo's contact point as the truth, K_I = 50, 200 ms after the
    onset (issue 15: median <= 1 cm, 90th percentile <= 3 cm, the correct link)."""
    import localization_eval as le
    table = le.table(mujoco_rows)
    le.print_table(mujoco_rows, "MuJoCo, clean (4 of each kind per link)")
    for link in (5, 6, 7):
        t = table[link]
        assert t["median"] <= 0.01 and t["p90"] <= 0.03, t
    correct, runs = (sum(table[link][k] for link in (5, 6, 7)) for k in ("correct", "runs"))
    assert correct >= 0.95 * runs, table


def test_mujoco_a_wrong_link_is_one_the_residual_cannot_tell_from_the_right_one(mujoco_rows):
    """Where the answer's link is wrong, the right one is among the candidate links (those that fit
    as well) and the answer is flagged link-ambiguous; over the subset the right link is among
    the candidates in at least 95 % of the runs (the full set: docs/localization.md). The flags
    are checked over the runs left out of the set too: the wrong links are mostly theirs, where
    the residual cannot tell the link from the one before."""
    found = [r for r in mujoco_rows if r.get("found")]
    wrong = [r for r in found if not r["correct_link"]]
    kept = [r for r in found if r["in_set"]]
    among = sum(r["among_candidates"] for r in kept)
    print(f"the right link among the candidates in {among}/{len(kept)} of the set; over it and the runs left out, "
          f"{len(wrong)} wrong, {sum(r['link_ambiguous'] for r in wrong)} of them flagged")
    assert among >= 0.95 * len(kept)
    # the runs left out are not unguarded: over every run the right link is a candidate in >= 90 %
    assert sum(r["among_candidates"] for r in found) >= 0.9 * len(found)
    assert all(r["correct_link"] or r["link_ambiguous"] or not r["among_candidates"] for r in found)
    assert sum(r["link_ambiguous"] for r in wrong) >= 0.5 * len(wrong)


def test_mujoco_contacts_on_the_proximal_links_are_narrowed_to_centimetres(mujoco_rows):
    """Links 2 and 4: median <= 5 cm with the temporal method (link 3, whose shell is coaxial
    with its own joint, misses it: docs/localization.md)."""
    import localization_eval as le
    table = le.table(mujoco_rows)
    for link in (2, 4):
        assert table[link]["median"] <= 0.05, table[link]
