"""URDF export (robot/urdf.py) re-imported by Pinocchio against KinematicsModel."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.cli import main
from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.robot.description import parse_description
from hybrid_qp.robot.urdf import ROOT_LINK, to_urdf, urdf_name, write_urdf


def _urdf_q(umodel: pin.Model, model, qj: np.ndarray, T: pin.SE3) -> np.ndarray:
    """The URDF model's configuration for (T_world_B, qj); continuous joints as (cos, sin)."""
    q = np.zeros(umodel.nq)
    q[:7] = pin.SE3ToXYZQUAT(T)
    for name, val in zip(model.joint_names, qj):
        jm = umodel.joints[umodel.getJointId(urdf_name(name, "joint"))]
        if jm.nq == 2:
            q[jm.idx_q:jm.idx_q + 2] = np.cos(val), np.sin(val)
        else:
            q[jm.idx_q] = val
    return q


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_urdf_reimport_matches_model(robot, request, tmp_path, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    path = write_urdf(model.description, tmp_path / f"{robot}.urdf")
    umodel = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    udata = umodel.createData()
    assert umodel.nv == 6 + model.n_joints
    assert umodel.existFrame(ROOT_LINK)
    # limits and velocities of every joint
    for j, name in zip(model.joints, model.joint_names):
        jid = umodel.getJointId(urdf_name(name, "joint"))
        assert jid < umodel.njoints, name
        jm = umodel.joints[jid]
        assert umodel.velocityLimit[jm.idx_v] == pytest.approx(j.velocity, abs=1e-15)
        if np.isfinite(j.lower):
            assert umodel.lowerPositionLimit[jm.idx_q] == pytest.approx(j.lower, abs=1e-15)
            assert umodel.upperPositionLimit[jm.idx_q] == pytest.approx(j.upper, abs=1e-15)
            assert jm.shortname() == ("JointModelRZ" if j.type == "revolute" else "JointModelPZ")
        else:
            assert jm.shortname() == "JointModelRUBZ"
    assert sum(i.mass for i in umodel.inertias) == pytest.approx(model.total_mass, abs=1e-12)
    rng = np.random.default_rng(123)
    worst = 0.0
    for _ in range(25):
        qj = random_q(model, rng)
        T = pin.exp6(pin.Motion(rng.normal(size=6)))
        q = _urdf_q(umodel, model, qj, T)
        pin.framesForwardKinematics(umodel, udata, q)
        for li in model.limbs:
            name = f"{li.limb.name}/end"
            ref = model.frame_pose(name, qj, T).homogeneous
            got = udata.oMf[umodel.getFrameId(urdf_name(name))].homogeneous
            worst = max(worst, float(np.abs(got - ref).max()))
            for jn in li.limb.joints:
                fname = f"{li.limb.name}/{jn.name}"  # the D-H frame of each row
                got = udata.oMf[umodel.getFrameId(urdf_name(fname))].homogeneous
                worst = max(worst, float(np.abs(got - model.frame_pose(fname, qj, T)
                                              .homogeneous).max()))
        np.testing.assert_allclose(pin.centerOfMass(umodel, udata, q), model.com(qj, T),
                                   rtol=0, atol=1e-12)
    assert worst < 1e-12


def test_urdf_document_structure(silo4_model):
    root = ET.fromstring(to_urdf(silo4_model.description))
    assert root.tag == "robot" and root.get("name") == "silo4"
    links = {ln.get("name") for ln in root.findall("link")}
    joints = {jn.get("name"): jn for jn in root.findall("joint")}
    # B + per leg: mount, 7 x (moving link, D-H frame), end
    assert len(links) == 1 + 4 * (1 + 2 * 7 + 1)
    assert {"B", "leg1__mount", "leg1__hip__link", "leg1__hip__dh", "leg1__end"} <= links
    assert joints["leg1__hip"].get("type") == "revolute"
    assert joints["leg1__wheel"].get("type") == "continuous"
    assert joints["leg1__end__fixed"].get("type") == "fixed"
    # the leg-end hangs from the wheel's carrier (the sole's D-H frame), not from the wheel
    assert joints["leg1__end__fixed"].find("parent").get("link") == "leg1__sole__dh"
    lim = joints["leg1__knee"].find("limit")
    assert float(lim.get("lower")) == pytest.approx(np.radians(-160.0), abs=1e-15)
    assert float(lim.get("velocity")) == pytest.approx(np.radians(90.0), abs=1e-15)
    mass = root.find("link[@name='leg1__hip__link']/inertial/mass")
    assert float(mass.get("value")) == 0.9


def test_urdf_name_mapping():
    assert urdf_name("leg1/hip") == "leg1__hip__dh"
    assert urdf_name("leg1/hip", "joint") == "leg1__hip"
    assert urdf_name("leg1/hip", "link") == "leg1__hip__link"
    assert urdf_name("leg1/end") == "leg1__end"
    assert urdf_name("leg1/mount") == "leg1__mount"


def test_urdf_name_collision_is_an_error():
    joint = {"role": "active", "dh": [0, 0, 0.1, 0], "lower": -1, "upper": 1, "velocity": 1}
    d = parse_description({
        "name": "clash", "body": {"mass": 1.0, "size": [0.1, 0.1, 0.1]},
        "limbs": [
            {"name": "a__b", "kind": "leg", "mount": {"xyz": [0, 0, 0]},
             "joints": [dict(joint, name="c")], "end": {"kind": "foot"}},
            {"name": "a", "kind": "leg", "mount": {"xyz": [0, 0, 0]},
             "joints": [dict(joint, name="b__c")], "end": {"kind": "foot"}},
        ]})
    with pytest.raises(DescriptionError, match="collides"):
        to_urdf(d)


def test_cli_urdf(tmp_path, capsys):
    out = tmp_path / "sub" / "rover.urdf"
    assert main(["urdf", "--robot", "rover", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    umodel = pin.buildModelFromUrdf(str(out), pin.JointModelFreeFlyer())
    assert umodel.existFrame("arm__end") and umodel.existFrame("lm__end")
