"""The same scenario twice gives bitwise-identical traces through Python (issue 8): the elastic
simulation with sensor noise (seeded) through a collision and strategy 3, and the rigid pipeline
driven tick by tick from Python against the rigid plant through a reflex; within one process,
and in two fresh interpreter processes (compared by a SHA-256 of every array).
A different noise seed must change the elastic trace, or the comparison would prove nothing."""

import hashlib
import subprocess
import sys

import numpy as np

import safereflex
from safereflex import reproduce

SCENARIO = r"""
import hashlib, sys
import numpy as np
import safereflex
from safereflex import reproduce

def elastic(seed):
    model = safereflex.models.lwr3()
    cfg = reproduce.balloon_config(model, "fast", 3, duration=0.9, sensors=True)
    cfg.sensors.seed = seed
    return safereflex.simulate_elastic(model, cfg)

def rigid():
    model = safereflex.models.lwr3()
    pipe, plant = safereflex.RigidPipeline(model), safereflex.RigidPlant(model)
    q0 = np.array([0.3, 0.6, -0.2, -1.0, 0.4, 0.5, -0.3])
    push = np.array([5.0, -22.0, 4.0, 18.0, 0, 0, 0])
    plant.set_state(q0, np.zeros(7))
    tau, rows = np.zeros(7), []
    for k in range(1500):
        out = pipe.tick(plant.q, plant.qd, tau, q_d=q0, sequence=k)
        tau = out.tau_cmd
        rows.append(np.concatenate([plant.q, out.r, tau, [out.sigma, int(out.state)]]))
        plant.step(1e-3, tau, tau_K=push if 300 <= k < 350 else None)
    return {"rows": np.array(rows), "events": repr(pipe.events())}

def digest(trace):
    h = hashlib.sha256()
    for key in sorted(trace):
        v = trace[key]
        h.update(key.encode())
        h.update(np.ascontiguousarray(v).tobytes() if isinstance(v, np.ndarray) else repr(v).encode())
    return h.hexdigest()
"""

ns = {}
exec(SCENARIO, ns)  # noqa: S102 - the same text the subprocesses run


def test_elastic_simulation_is_bitwise_repeatable_and_the_seed_matters():
    a, b, other = ns["elastic"](7), ns["elastic"](7), ns["elastic"](8)
    assert set(a) == set(b)
    for key in a:
        if isinstance(a[key], np.ndarray):
            assert np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f"), key  # NaN: no estimate
    assert ns["digest"](a) == ns["digest"](b)
    assert ns["digest"](a) != ns["digest"](other)
    # the run did go through a collision and the reaction
    states = np.asarray(a["state"])
    assert (states == int(safereflex.OperationState.reflex)).any()


def test_rigid_pipeline_from_python_is_bitwise_repeatable():
    a, b = ns["rigid"](), ns["rigid"]()
    assert np.array_equal(a["rows"], b["rows"]) and a["events"] == b["events"]
    assert (a["rows"][:, -1] == int(safereflex.OperationState.reflex)).any()


def test_two_processes_give_the_same_traces():
    script = SCENARIO + "\nprint(digest(elastic(7)), digest(rigid()))\n"
    runs = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout.split()
            for _ in range(2)]
    assert runs[0] == runs[1]
    assert runs[0] == [ns["digest"](ns["elastic"](7)), ns["digest"](ns["rigid"]())]
