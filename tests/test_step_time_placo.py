"""benchmarks/step_time.py's PlaCo side that runs without the PlaCo venv: the URDF PlaCo gets,
the steps file (written and read back as the harness reads it), the walking-step list pink and
PlaCo share, and the skip without a venv."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from bench_scripts import bench_module
from control_problems import random_problem, silo4_partitions


@pytest.fixture(scope="module")
def st():
    return bench_module("step_time")


def _recorded(model, phases, seed=3):
    """Steps shaped as ``record_problems`` keeps them."""
    parts = silo4_partitions(model)
    rng = np.random.default_rng(seed)
    rec = []
    for k, (mode, phase) in enumerate(phases):
        pb = random_problem(model, parts, rng, mode, phase)
        rec.append(dict(part=pb.system.part, qj=pb.qj.copy(), R=pb.R_world_B.copy(),
                        Y=pb.Y_rate.copy(), E=pb.E.copy(), contact=list(pb.contact_legs),
                        dt=pb.dt, t=0.01 * k))
    return rec


def test_placo_urdf_is_the_model_with_one_dof_wheels(st, silo4_model, random_q):
    m = silo4_model
    u = pin.buildModelFromXML(st.placo_urdf(m), pin.JointModelFreeFlyer())
    assert (u.nq, u.nv) == (m.model.nq, m.model.nv)  # no (cos, sin) wheel
    assert all(j.nq == 1 for j in list(u.joints)[2:])
    np.testing.assert_array_equal(u.velocityLimit, m.model.velocityLimit)
    np.testing.assert_array_equal(u.lowerPositionLimit[7:], m.model.lowerPositionLimit[7:])
    np.testing.assert_array_equal(u.upperPositionLimit[7:], m.model.upperPositionLimit[7:])


def test_steps_file_round_trip_and_poses(st, silo4_model, tmp_path):
    m = silo4_model
    rec = _recorded(m, [("walking", "leg1"), ("rolling", "rolling"), ("walking", "leg3"),
                        ("walking", "none"), ("walking", "leg2")])
    steps = st.walking_steps(rec)
    assert [r["part"].swing for r in steps] == ["leg1", "leg3", "leg2"]
    arrays = st.placo_steps(m, steps)
    path = st.write_placo_steps(tmp_path / "steps.npz", arrays)
    with np.load(path, allow_pickle=False) as z:  # as placo_harness.load_steps reads it
        back = {k: z[k] for k in z.files}
    assert back.keys() == arrays.keys()
    for k, a in arrays.items():
        np.testing.assert_array_equal(back[k], a)
    legs = [li.limb.name for li in m.legs]
    assert list(back["legs"]) == [f"{leg}__end" for leg in legs]
    assert [legs[i] for i in back["swing"]] == ["leg1", "leg3", "leg2"]
    for i, r in enumerate(steps):
        np.testing.assert_array_equal(back["v_swing"][i], st.swing_velocity(r))
    np.testing.assert_array_equal(back["dt"], [r["dt"] for r in steps])
    np.testing.assert_allclose(back["posture_weight"], 1e-6)
    # the URDF model at q puts the leg ends where KinematicsModel does: same q mapping
    u = pin.buildModelFromXML(st.placo_urdf(m), pin.JointModelFreeFlyer())
    ud = u.createData()
    names = set(u.names)
    assert all(str(j) in names for j in back["posture_joints"])
    for i in range(len(steps)):
        pin.framesForwardKinematics(u, ud, back["q"][i])
        for k, f in enumerate(back["legs"]):
            np.testing.assert_allclose(ud.oMf[u.getFrameId(str(f))].translation,
                                       back["frame_pos"][i, k], atol=1e-12)


def test_time_placo_without_a_venv_is_none(st, silo4_model, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(st.PLACO_VENV_ENV, raising=False)
    assert st.placo_python(tmp_path / "v") == tmp_path / "v" / "bin" / "python"
    monkeypatch.setenv(st.PLACO_VENV_ENV, str(tmp_path / "env"))
    assert st.placo_python() == tmp_path / "env" / "bin" / "python"
    rec = _recorded(silo4_model, [("walking", "leg1")])
    assert st.time_placo(None, rec, tmp_path / "missing") is None
    assert "PlaCo skipped: no venv python" in capsys.readouterr().err
