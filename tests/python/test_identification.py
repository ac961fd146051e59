"""Contact identification (10), (15): point_jacobian and point_position against Pinocchio, F_K
recovered from r = J_K^T F_K, the singular stretched arm, and the errors for bad links and shapes.

A point on link i is given in the URDF frame of the link that joint i moves (robot_model.hpp,
Body::R_link), which is Pinocchio's joint frame: there we add an operational frame at the point
and take its LOCAL_WORLD_ALIGNED Jacobian, ours with the (linear; angular) rows swapped, and its
placement, our point_position.
"""

import numpy as np
import pinocchio as pin
import pytest

from safereflex._core import identify_contact, point_jacobian, point_position
from conftest import ALL_ROBOTS, load, random_states, rel_err, robot_source

TOL = 1e-9


class PinocchioPoints:
    """Pinocchio's Jacobian and position of a point given in the URDF frame of a joint's child link."""

    def __init__(self, name, model):
        path, _, _ = robot_source(name)
        self.pm = pin.buildModelFromUrdf(str(path))
        assert (self.pm.nq, self.pm.nv) == (model.dof, model.dof)
        self.joints = [self.pm.getJointId(jn) for jn in model.joint_names]

    def _frame(self, link, point):
        model = self.pm.copy()
        fid = model.addFrame(pin.Frame("contact", self.joints[link], pin.SE3(np.eye(3), np.asarray(point, float)),
                                       pin.FrameType.OP_FRAME))
        return model, model.createData(), fid

    def jacobian(self, q, link, point):
        model, data, fid = self._frame(link, point)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.vstack([J[3:], J[:3]])  # Pinocchio: (linear; angular); ours: (angular; linear)

    def position(self, q, link, point):
        model, data, fid = self._frame(link, point)
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid].translation


@pytest.mark.parametrize("name", ALL_ROBOTS)
def test_point_jacobian_and_position_match_pinocchio_in_the_urdf_link_frame(name):
    model = load(name)
    ref = PinocchioPoints(name, model)
    rng = np.random.default_rng(5)
    worst = worst_p = 0.0
    for q, _, _ in random_states(model, 8, 21):
        for link in range(model.dof):
            point = rng.uniform(-0.3, 0.3, 3)
            J = point_jacobian(model, q, link, point)
            assert J.shape == (6, model.dof)
            assert not J[:, link + 1:].any(), "columns after the link are zero"
            worst = max(worst, rel_err(J, ref.jacobian(q, link, point)))
            worst_p = max(worst_p, np.linalg.norm(point_position(model, q, link, point) - ref.position(q, link, point)))
    print(f"{name}: point Jacobian vs Pinocchio {worst:.1e}, point position {worst_p:.1e} m")
    assert worst <= TOL and worst_p <= 1e-12


def test_link_by_index_link_name_or_joint_name():
    model = load("lwr3")
    q = np.linspace(0.1, 0.7, 7)
    J = point_jacobian(model, q, 4, [0.0, 0.02, 0.1])
    for link in (np.int64(4), model.link_names[4], model.joint_names[4]):
        np.testing.assert_array_equal(point_jacobian(model, q, link, [0.0, 0.02, 0.1]), J)


@pytest.mark.parametrize("contact", ["force", "wrench"])
def test_recovers_pinocchio_contact_exactly(contact):
    # r from Pinocchio's Jacobian, F from ours: both libraries agree on J_K^T F_K.
    model = load("lwr3")
    ref = PinocchioPoints("lwr3", model)
    rng = np.random.default_rng(8)
    worst, used = 0.0, 0
    for q, _, _ in random_states(model, 20, 9):
        link = 6 if contact == "wrench" else int(rng.integers(2, 7))
        point = rng.uniform(-0.1, 0.1, 3)
        J = ref.jacobian(q, link, point)
        F = np.concatenate([rng.uniform(-5, 5, 3), rng.uniform(-40, 40, 3)])  # (moment, force)
        r = J[3:].T @ F[3:] if contact == "force" else J.T @ F
        est = identify_contact(model, q, r, link, point, contact=contact, damping=0.0, max_condition=1e4)
        assert set(est) == {"force", "moment", "sigma_max", "sigma_min", "condition", "ill_conditioned",
                            "fit_residual", "damping"}
        assert est["damping"] == 0.0
        assert est["fit_residual"] <= TOL * np.linalg.norm(r)
        if est["ill_conditioned"]:
            continue
        used += 1
        if contact == "force":
            assert est["moment"] is None
            worst = max(worst, rel_err(est["force"], F[3:]))
        else:
            worst = max(worst, rel_err(np.concatenate([est["moment"], est["force"]]), F))
    print(f"{contact}: {used} of 20 used, worst rel error {worst:.1e}")
    assert used >= 10
    assert worst <= TOL


def test_default_damping_and_conditioning():
    model = load("lwr3")
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.8, 0.1])
    point = [0.0, 0.0, 0.1]
    f = np.array([10.0, -5.0, 3.0])
    r = point_jacobian(model, q, 6, point)[3:].T @ f
    est = identify_contact(model, q, r, 6, point)
    assert est["damping"] == pytest.approx(1e-6 * est["sigma_max"], rel=1e-12)
    assert est["condition"] == pytest.approx(est["sigma_max"] / est["sigma_min"])
    assert not est["ill_conditioned"]
    np.testing.assert_allclose(est["force"], f, rtol=0, atol=1e-9 * np.linalg.norm(f) * est["condition"] ** 2)
    assert identify_contact(model, q, r, 6, point, max_condition=1.0)["ill_conditioned"]


def test_stretched_arm_is_ill_conditioned_and_finite():
    # q = 0: the point on the arm axis moves only along one horizontal line; a force along
    # the arm axis gives r = 0 and is invisible.
    model = load("lwr3")
    q = np.zeros(7)
    for f in ([0.0, 0.0, 30.0], [10.0, 5.0, 30.0]):
        r = point_jacobian(model, q, 6, [0, 0, 0.05])[3:].T @ np.array(f)
        est = identify_contact(model, q, r, "lwr3_link_7", [0, 0, 0.05])
        assert est["ill_conditioned"] and est["condition"] > 1e10
        assert np.all(np.isfinite(est["force"]))
        assert abs(est["force"][2]) < 1e-9


def test_few_joints_before_link():
    model = load("lwr3")
    q = np.full(7, 0.4)
    r = np.zeros(7)
    r[:2] = [1.0, 2.0]
    est = identify_contact(model, q, r, 1, [0.1, 0.0, 0.1])
    assert est["ill_conditioned"] and est["sigma_min"] == 0.0 and est["condition"] == np.inf
    assert np.all(np.isfinite(est["force"]))


def test_wrong_link_gives_large_fit_residual():
    model = load("lwr3")
    q = np.array([0.3, 0.5, -0.2, -1.2, 0.4, 0.8, 0.1])
    r = point_jacobian(model, q, 5, [0, 0.05, 0.1])[3:].T @ np.array([10.0, -20.0, 5.0])
    right = identify_contact(model, q, r, 5, [0, 0.05, 0.1])["fit_residual"]
    wrong = identify_contact(model, q, r, 2, [0, 0.05, 0.1])["fit_residual"]
    assert right < 1e-9 * np.linalg.norm(r)
    assert wrong > 0.05 * np.linalg.norm(r)


def test_errors_name_the_argument():
    model = load("lwr3")
    q, r, p = np.zeros(7), np.ones(7), [0, 0, 0.1]
    with pytest.raises(ValueError, match=r"link: unknown link \"hand\".*lwr3_link_1.*lwr3_joint_7"):
        identify_contact(model, q, r, "hand", p)
    with pytest.raises(ValueError, match=r"link: expected a body index in \[0, 7\), got 7"):
        point_jacobian(model, q, 7, p)
    with pytest.raises(ValueError, match=r"link: expected a body index in \[0, 7\), got -1"):
        identify_contact(model, q, r, -1, p)
    with pytest.raises(ValueError, match="link: expected a body index .int. or a link or joint name"):
        identify_contact(model, q, r, 2.0, p)
    with pytest.raises(ValueError, match=r"q: expected shape \(7,\), got \(6,\)"):
        identify_contact(model, np.zeros(6), r, 3, p)
    with pytest.raises(ValueError, match=r"r: expected shape \(7,\), got \(7, 1\)"):
        identify_contact(model, q, r[:, None], 3, p)
    with pytest.raises(ValueError, match=r"point: expected shape \(3,\), got \(2,\)"):
        point_jacobian(model, q, 3, [0, 1])
    with pytest.raises(ValueError, match="r: non-finite value"):
        identify_contact(model, q, np.full(7, np.nan), 3, p)
    with pytest.raises(ValueError, match='contact: expected "force" or "wrench", got "torque"'):
        identify_contact(model, q, r, 3, p, contact="torque")
    with pytest.raises(ValueError, match="damping: expected a finite lambda >= 0"):
        identify_contact(model, q, r, 3, p, damping=-1.0)
    with pytest.raises(ValueError, match="max_condition: expected a condition number >= 1"):
        identify_contact(model, q, r, 3, p, max_condition=0.5)
