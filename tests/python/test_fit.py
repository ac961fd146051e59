"""The model fit (issue 16, safereflex.fit_model and `safereflex fit`).

- The regressor against Pinocchio (independent): p = M qd = Y_p pi and C^T qd - g = Y_h pi.
- Exact data from Pinocchio for a perturbed Panda with friction and torque offsets: the fit of the
  nominal model recovers the identifiable (base) parameters to 1e-6 relative.
- Any input gives a real body: a log far too short to excite the arm still yields a physically
  consistent model, which the report says is mostly unidentified instead of inventing it.
- The fitted URDF and drive file load back into the same model.
- The real Panda log (../shared/data/panda-exciting-trajectory): fitted on the first 60 %, judged
  on the last 40 % with the momentum residual (K_I = 25, measured torques) against the URDF's.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import safereflex
from conftest import REAL_ROBOTS, SHARED, load, random_states, rel_err
from safereflex.fit import RANK_TOL, drive_toml, fit_model, fitted_urdf, parameter_sizes
from test_panda_log import load_log


@pytest.mark.parametrize("name", ["lwr3", "panda", "ur5"])
def test_the_regressor_gives_pinocchios_momentum_and_lagrangian_gradient(name):
    model = load(name)
    path = REAL_ROBOTS[name][0] if name in REAL_ROBOTS else safereflex.models.MODEL_DIR / f"{name}.urdf"
    pm = pin.buildModelFromUrdf(str(path))
    pd = pm.createData()
    dyn = safereflex.Dynamics(model)
    pi = safereflex.inertial_parameters(model)
    worst = 0.0
    for q, qd, _ in random_states(model, 8, 1):
        Y_p, Y_h = dyn.observer_regressor(q, qd)
        M = pin.crba(pm, pd, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(pm, pd, q, qd).copy()
        g = pin.computeGeneralizedGravity(pm, pd, q).copy()
        worst = max(worst, rel_err(Y_p @ pi, M @ qd), rel_err(Y_h @ pi, C.T @ qd - g))
    assert worst < 1e-10


def perturbed_panda_urdf(seed=0):
    """The Panda URDF with every link's mass, centre of mass and principal inertias moved (a real
    body still: the diagonal inertia scaled keeps the triangle inequality only if all three move
    alike, so they do)."""
    path, _, _ = REAL_ROBOTS["panda"]
    root = ET.parse(path).getroot()
    rng = np.random.default_rng(seed)
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * (1 + 0.2 * rng.uniform(-1, 1))))
        origin = inertial.find("origin")
        xyz = np.array([float(x) for x in origin.get("xyz").split()]) + 0.02 * rng.uniform(-1, 1, 3)
        origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
        inertia = inertial.find("inertia")
        scale = 1 + 0.2 * rng.uniform(-1, 1)
        for key in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
            inertia.set(key, repr(float(inertia.get(key)) * scale))
    return ET.tostring(root, encoding="unicode")


# the true friction of the exact-data test, per joint
VISCOUS = np.linspace(0.05, 0.3, 7)
COULOMB = np.linspace(0.4, 0.1, 7)
OFFSET = np.linspace(-0.2, 0.25, 7)
SCALE = np.full(7, 0.05)


def exciting_motion(model, duration, dt, seed=2):
    """A sum of sines per joint inside the limits, with its exact velocity and acceleration."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, dt)
    mid = 0.5 * (model.q_min + model.q_max)
    span = 0.25 * (model.q_max - model.q_min)
    q, qd, qdd = (np.tile(mid, (len(t), 1)) * (k == 0) for k in range(3))
    for w in (0.6, 1.3, 2.1):
        a = span / 3 * rng.uniform(0.5, 1.0, 7)
        phase = rng.uniform(0, 2 * np.pi, 7)
        arg = np.outer(t, np.full(7, w)) + phase
        q = q + a * np.sin(arg)
        qd = qd + a * w * np.cos(arg)
        qdd = qdd - a * w * w * np.sin(arg)
    return t, q, qd, qdd


def pinocchio_torques(pm, q, qd, qdd, dt, held):
    """The torques of the perturbed Panda along the motion, from Pinocchio, plus the true friction.
    held=False: the continuous inverse dynamics at each sample (rnea). held=True: the torque a
    zero-order hold applies over each step so that the momentum balance holds exactly over it,
    tau_k = (p_k+1 - p_k) / h - (b_k + b_k+1) / 2 with p = M qd and b = C^T qd - g - tau_f from
    Pinocchio (crba, Coriolis matrix, gravity): the observer's own discretisation, so the data
    carry no integration error."""
    pd = pm.createData()
    friction = VISCOUS * qd + COULOMB * np.tanh(qd / SCALE) + OFFSET
    if not held:
        return np.array([pin.rnea(pm, pd, q[k], qd[k], qdd[k]) for k in range(len(q))]) + friction
    p, b = np.zeros_like(q), np.zeros_like(q)
    for k in range(len(q)):
        M = pin.crba(pm, pd, q[k]).copy()
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(pm, pd, q[k], qd[k]).copy()
        g = pin.computeGeneralizedGravity(pm, pd, q[k]).copy()
        p[k], b[k] = M @ qd[k], C.T @ qd[k] - g - friction[k]
    tau = np.zeros_like(q)
    tau[:-1] = (p[1:] - p[:-1]) / dt - 0.5 * (b[:-1] + b[1:])
    return tau


@pytest.mark.parametrize("held, dt, tolerance", [(True, 1e-3, 1e-6), (False, 2e-4, 2e-5)])
def test_exact_data_gives_the_identifiable_parameters(held, dt, tolerance):
    """Held: exact for the discrete residual, so the base parameters come back to 1e-6. The
    continuous rnea torques carry the trapezoid's O(h^2) error into the weakest identifiable
    directions (singular values down to ~1e-6 of the largest on this 3 s motion): 2e-5 at 5 kHz."""
    truth_urdf = perturbed_panda_urdf()
    _, base, tip = REAL_ROBOTS["panda"]
    pm = pin.buildModelFromXML(truth_urdf)
    nominal = load("panda")
    truth = safereflex.RobotModel.from_urdf_string(truth_urdf, base_link=base, tip_link=tip).with_friction(
        viscous=VISCOUS, coulomb=COULOMB, velocity_scale=SCALE, offset=OFFSET)
    t, q, qd, qdd = exciting_motion(nominal, 3.0, dt)
    tau = pinocchio_torques(pm, q, qd, qdd, dt, held)
    torque = "held" if held else "sampled"
    fitted, report = fit_model(nominal, t, q, qd, tau, torque, holdout=0.0, velocity_scale=SCALE)
    assert report["solver"]["converged"], report["solver"]
    # the identifiable directions, from this log's own regressor (parameters scaled as the fit does)
    Phi, y = safereflex.residual_regression(nominal, q, qd, tau, t=t, velocity_scale=SCALE, torque=torque)
    sizes = parameter_sizes(nominal)
    _, s, Vt = np.linalg.svd((Phi.reshape(-1, Phi.shape[2]) * sizes), full_matrices=False)
    basis = Vt[s > RANK_TOL * s[0]]
    beta = lambda theta: basis @ (theta / sizes)
    true_theta = safereflex.residual_parameters(truth)
    fit_theta = safereflex.residual_parameters(fitted)
    err = rel_err(beta(fit_theta), beta(true_theta))
    before = rel_err(beta(safereflex.residual_parameters(nominal)), beta(true_theta))
    print(f"\nrank {len(basis)} of {len(sizes)}; base parameters off by {err:.1e} (the nominal model: {before:.1e}); "
          f"residual rms {np.array(report['train']['after']['rms']).max():.1e} N m")
    assert report["identifiable"]["rank"] == len(basis)
    assert before > 1e-2  # the perturbation is not negligible: the comparison could fail
    assert err < tolerance
    # friction and offsets are identifiable one by one here
    n = 7
    assert np.allclose(fit_theta[10 * n:], np.concatenate([VISCOUS, COULOMB, OFFSET]), rtol=0, atol=10 * tolerance)


def test_a_log_too_short_to_excite_anything_still_gives_a_real_body_and_says_so():
    model = load("panda")
    t, q, qd, tau = load_log()
    short = slice(0, 150)  # 0.15 s
    fitted, report = fit_model(model, t[short], q[short], qd[short], tau[short], holdout=0.0)
    margins = np.array(report["consistency_margin"])
    ident = report["identifiable"]
    print(f"\nrank {ident['rank']} of {ident['parameters']}, {len(ident['not_identifiable'])} not identifiable; "
          f"margins {margins.min():.1e}")
    assert np.all(margins > 0)
    assert np.all(safereflex.consistency_margin(safereflex.inertial_parameters(fitted).reshape(-1, 10)) > 0)
    assert ident["rank"] < ident["parameters"] - 10  # most is not identifiable from 0.15 s
    # what is not identifiable keeps the given model's value
    theta0, theta = safereflex.residual_parameters(model), safereflex.residual_parameters(fitted)
    names = safereflex.fit.parameter_names(model)
    for name in ident["not_identifiable"]:
        i = names.index(name)
        assert theta[i] == pytest.approx(theta0[i], rel=1e-3, abs=1e-6 * parameter_sizes(model)[i]), name


def test_the_fitted_urdf_and_drive_file_load_back_into_the_fitted_model(tmp_path):
    model = load("panda")
    t, q, qd, tau = load_log()
    part = slice(0, 3000)
    fitted, report = fit_model(model, t[part], q[part], qd[part], tau[part], holdout=0.3)
    path, base, tip = REAL_ROBOTS["panda"]
    (tmp_path / "fitted.urdf").write_text(fitted_urdf(path.read_text(), fitted, base, tip))
    (tmp_path / "fitted.drive.toml").write_text(drive_toml(fitted, report))
    again = safereflex.RobotModel.from_urdf(tmp_path / "fitted.urdf", base_link=base, tip_link=tip,
                                            drive_file=tmp_path / "fitted.drive.toml")
    a, b = safereflex.residual_parameters(again), safereflex.residual_parameters(fitted)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    assert np.array_equal(again.friction_velocity_scale, fitted.friction_velocity_scale)
    assert not again.has_drive  # a friction-only file


def test_bad_input_is_named():
    model = load("panda")
    t = np.arange(10) * 1e-3
    q = np.zeros((10, 7))
    with pytest.raises(ValueError, match="holdout"):
        fit_model(model, t, q, q, q, holdout=1.0)
    with pytest.raises(ValueError, match=r"qd: expected shape \(10, 7\)"):
        fit_model(model, t, q, q[:, :6], q)
    with pytest.raises(ValueError, match="too short"):
        fit_model(model, t[:3], q[:3], q[:3], q[:3], holdout=0.5)


@pytest.fixture(scope="module")
def panda_fit():
    t, q, qd, tau = load_log()
    return fit_model(load("panda"), t, q, qd, tau, holdout=0.4)


def test_the_fit_lowers_the_held_out_residual_of_the_real_panda(panda_fit):
    _, report = panda_fit
    h = report["holdout"]
    rms0, rms1 = np.array(h["before"]["rms"]), np.array(h["after"]["rms"])
    floor0, floor1 = np.array(h["before"]["floor"]), np.array(h["after"]["floor"])
    ratio = rms1 / rms0
    print("\njoint  rms URDF  rms fitted  ratio  floor URDF  floor fitted   [N m], held-out 40 %")
    for j in range(7):
        print(f"{j + 1:5d}  {rms0[j]:8.3f}  {rms1[j]:10.3f}  {ratio[j]:5.2f}  {floor0[j]:10.2f}  {floor1[j]:12.2f}")
    print(f"mean ratio {ratio.mean():.3f}; thresholds {np.round(report['thresholds']['r_low'], 2)}")
    assert report["solver"]["converged"], report["solver"]
    assert np.all(ratio < 1)
    # at least 40 % lower on average, and better than the plain least-squares probe of the issue,
    # whose ratios [0.24 0.36 0.26 0.30 0.13 0.18 0.08] / [0.35 0.72 0.39 0.57 0.32 0.21 0.27] average 0.56
    assert ratio.mean() <= 0.56
    assert np.all(floor1 <= floor0)  # the probe raised joints 2 and 6
    assert np.all(np.array(report["consistency_margin"]) > 0)


def test_the_command_writes_a_model_that_replays_with_a_lower_floor(tmp_path):
    from safereflex import cli

    path, base, tip = REAL_ROBOTS["panda"]
    log = SHARED / "data" / "panda-exciting-trajectory"
    out = tmp_path / "fit"
    assert cli.main(["fit", str(log), "--urdf", str(path), "--base", base, "--tip", tip, "--out", str(out)]) == 0
    for name in ("fitted.urdf", "fitted.drive.toml", "report.json", "fit.png", "manifest.json"):
        assert (out / name).is_file(), name
    fitted = safereflex.RobotModel.from_urdf(out / "fitted.urdf", base_link=base, tip_link=tip,
                                             drive_file=out / "fitted.drive.toml")
    t, q, qd, tau = load_log()
    r0 = safereflex.momentum_residual(load("panda"), q, qd, tau, t=t, K_I=25.0)
    r1 = safereflex.momentum_residual(fitted, q, qd, tau, t=t, K_I=25.0)
    assert np.all(np.abs(r1).max(axis=0) < np.abs(r0).max(axis=0))  # over the whole log, every joint
    assert cli.main(["fit", str(log), "--urdf", str(tmp_path / "none.urdf"), "--base", base, "--tip", tip]) == 2


def test_a_body_on_the_edge_of_the_real_set_and_a_step_limit_are_handled():
    """A flat disk (ixx + iyy = izz, which the loader accepts) in the starting model: the fit starts
    strictly inside anyway and ends with a real body. A step limit too low to finish is reported
    as not converged."""
    path, base, tip = REAL_ROBOTS["panda"]
    root = ET.parse(path).getroot()
    inertia = next(l for l in root.findall("link") if l.get("name") == "panda_link6").find("inertial/inertia")
    for key, value in (("ixx", "0.01"), ("iyy", "0.01"), ("izz", "0.02"), ("ixy", "0"), ("ixz", "0"), ("iyz", "0")):
        inertia.set(key, value)
    disk = safereflex.RobotModel.from_urdf_string(ET.tostring(root, encoding="unicode"), base_link=base, tip_link=tip)
    assert safereflex.consistency_margin(safereflex.inertial_parameters(disk).reshape(-1, 10))[5] <= 1e-12
    t, q, qd, tau = load_log()
    part = slice(0, 1500)
    fitted, report = fit_model(disk, t[part], q[part], qd[part], tau[part], holdout=0.0)
    assert report["solver"]["converged"]
    assert np.all(np.array(report["consistency_margin"]) > 0)
    _, cut = fit_model(load("panda"), t[part], q[part], qd[part], tau[part], holdout=0.0, velocity_scale=0.05,
                       max_steps=10)
    assert not cut["solver"]["converged"] and cut["solver"]["message"].startswith("step limit")


def test_the_urdf_writer_moves_a_fixed_childs_share_onto_its_body(tmp_path):
    """UR5 with 0.5 kg on tool0 (a fixed child behind a turned joint, merged into wrist 3): other
    inertias written and read back give the same bodies, and tool0 loses its <inertial>."""
    path, base, tip = REAL_ROBOTS["ur5"]
    root = ET.fromstring(path.read_text(), parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    tool = next(l for l in root.findall("link") if l.get("name") == "tool0").find("inertial")
    tool.find("mass").set("value", "0.5")
    tool.find("origin").set("xyz", "0.01 -0.02 0.05")
    for key, value in (("ixx", "0.002"), ("iyy", "0.003"), ("izz", "0.004")):
        tool.find("inertia").set(key, value)
    text = ET.tostring(root, encoding="unicode")
    model = safereflex.RobotModel.from_urdf_string(text, base_link=base, tip_link=tip)
    pi = safereflex.inertial_parameters(model)
    pi[10:] *= 1.1  # other (still real) bodies: every parameter but the first body's scaled alike
    other = model.with_inertial_parameters(pi)
    written = fitted_urdf(text, other, base, tip)
    again = safereflex.RobotModel.from_urdf_string(written, base_link=base, tip_link=tip)
    assert np.abs(safereflex.inertial_parameters(again) - pi).max() <= 1e-12 * np.abs(pi).max()
    assert next(l for l in ET.fromstring(written).findall("link") if l.get("name") == "tool0").find("inertial") is None
    assert "<!-- cut from ur_description" in written  # comments kept
