"""URDF import (robot/urdf_import.py): URDF -> description -> URDF keeps every frame.

The reference is Pinocchio reading the original URDF; the import is read back through the
description schema, exported by robot/urdf.py and read by Pinocchio again. At random
configurations every joint's moved link, every leg-end frame, the whole robot's mass and CoM
must agree to 1e-9 (a link of the export equals the original link times one constant
transform, the same at every configuration).
"""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from bench_scripts import bench_module

from hybrid_qp.cli import main
from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.robot.description import load_description, parse_description
from hybrid_qp.robot.urdf import to_urdf
from hybrid_qp.robot.urdf_import import (
    ImportResult,
    description_toml,
    import_urdf,
    load_mapping,
    parse_mapping,
    read_srdf_state,
)

TOL = 1e-9


def _erd_robots() -> Path | None:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


ERD = _erd_robots()
needs_erd = pytest.mark.skipif(
    ERD is None, reason="example-robot-data is not installed (pip install -e '.[bench]')")


def _set(model: pin.Model, q: np.ndarray, joint: str, value: float) -> None:
    jm = model.joints[model.getJointId(joint)]
    if jm.nq == 2:  # continuous: (cos, sin)
        q[jm.idx_q:jm.idx_q + 2] = math.cos(value), math.sin(value)
    else:
        q[jm.idx_q] = value


def roundtrip_errors(urdf: Path | str, result: ImportResult, n: int = 20, seed: int = 7
                     ) -> dict[str, float]:
    """Largest frame / CoM / mass differences between the original URDF and the exported
    import over ``n`` random configurations (and a random base pose)."""
    desc = parse_description(result.data)
    om = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    em = pin.buildModelFromXML(to_urdf(desc), pin.JointModelFreeFlyer())
    od, ed = om.createData(), em.createData()
    rng = np.random.default_rng(seed)
    limb_joints = {(lb.name, j) for lb in result.limbs for j in lb.joints}
    pairs = []  # (original frame id, exported frame id)
    for lb in result.limbs:
        for j in lb.joints:
            pairs.append((_child_frame(om, j), em.getFrameId(f"{lb.name}__{j}__link"), None))
        pairs.append((om.getFrameId(lb.end_parent), em.getFrameId(f"{lb.name}__end"),
                      pin.SE3(lb.end_offset)))
    for oid, eid, _ in pairs:
        assert oid < len(om.frames) and eid < len(em.frames)
    worst = {"frame": 0.0, "end": 0.0, "com": 0.0, "mass": 0.0, "end_direct": 0.0}
    worst["mass"] = abs(sum(i.mass for i in om.inertias) - sum(i.mass for i in em.inertias))
    consts = None
    descj = {(lb.name, j.name): j for lb in desc.limbs for j in lb.joints}
    for trial in range(n + 1):
        T = pin.SE3.Identity() if trial == 0 else pin.exp6(pin.Motion(rng.normal(size=6)))
        qo, qe = pin.neutral(om), pin.neutral(em)
        qo[:7] = qe[:7] = pin.SE3ToXYZQUAT(T)
        for name, v in result.locked.items():
            _set(om, qo, name, v)
        for name, v in result.q0.items():
            if name not in result.locked:
                _set(om, qo, name, v)
        for limb, jn in limb_joints:
            dj = descj[(limb, jn)]
            if trial == 0 or dj.role == "locked":
                v = dj.q0
            else:
                lo = dj.lower if math.isfinite(dj.lower) else -math.pi
                hi = dj.upper if math.isfinite(dj.upper) else math.pi
                v = rng.uniform(lo, hi)
            _set(om, qo, jn, v)
            _set(em, qe, f"{limb}__{jn}", v)
        pin.framesForwardKinematics(om, od, qo)
        pin.framesForwardKinematics(em, ed, qe)
        if consts is None:  # at q0: the constant transforms, and the ends' given offsets
            consts = [ed.oMf[eid].inverse() * od.oMf[oid] * (off or pin.SE3.Identity())
                      for oid, eid, off in pairs]
        for (oid, eid, off), C in zip(pairs, consts):
            ref = od.oMf[oid] * (off or pin.SE3.Identity())
            err = float(np.abs((ed.oMf[eid] * C).homogeneous - ref.homogeneous).max())
            key = "end" if off is not None else "frame"
            worst[key] = max(worst[key], err)
            if off is not None:  # the end frame itself, without any constant
                worst["end_direct"] = max(worst["end_direct"], float(np.abs(
                    ed.oMf[eid].homogeneous - ref.homogeneous).max()))
        co = pin.centerOfMass(om, od, qo)
        ce = pin.centerOfMass(em, ed, qe)
        worst["com"] = max(worst["com"], float(np.abs(co - ce).max()))
    return worst


def _child_frame(model: pin.Model, joint: str) -> int:
    """The BODY frame of the link a URDF joint moves."""
    jid = model.getJointId(joint)
    for k, fr in enumerate(model.frames):
        if fr.type == pin.FrameType.BODY and fr.parentJoint == jid and \
                fr.placement.isIdentity(1e-14):
            return k
    raise AssertionError(f"no body frame for {joint}")


# --------------------------------------------------------------------------- a random URDF
def _rand_origin(rng: np.random.Generator, scale: float = 0.2) -> str:
    xyz = " ".join(f"{v:.17g}" for v in rng.uniform(-scale, scale, 3))
    rpy = " ".join(f"{v:.17g}" for v in rng.uniform(-math.pi, math.pi, 3))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _inertial(rng: np.random.Generator) -> str:
    com = " ".join(f"{v:.17g}" for v in rng.uniform(-0.1, 0.1, 3))
    return (f'<inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{rng.uniform(0.2, 2):.17g}"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>')


def random_urdf(seed: int) -> str:
    """A 4-leg robot with arbitrary joint origins and axes (some parallel, some intersecting,
    a prismatic joint, fixed links in between), wheels (continuous, and revolute without
    limits) and a 6-joint arm; a torso joint carrying the arm and a sensor joint (a tree)."""
    rng = np.random.default_rng(seed)
    out = ['<?xml version="1.0"?>', '<robot name="randbot">',
           f'<link name="base">{_inertial(rng)}'
           '<collision><geometry><box size="0.6 0.4 0.2"/></geometry></collision></link>']

    def joint(name, jtype, parent, child, axis, limit=True, origin=None):
        lim = ('<limit lower="-2" upper="2" effort="10" velocity="5"/>' if limit
               else '<limit effort="10" velocity="20"/>')
        ax = " ".join(f"{v:.17g}" for v in axis)
        out.append(f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/>'
                   f'<child link="{child}"/>{origin or _rand_origin(rng)}<axis xyz="{ax}"/>'
                   f'{lim if jtype != "fixed" else ""}</joint>')

    for i, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]):
        parent = "base"
        axes = [rng.normal(size=3), np.array([0, 1.0, 0]), np.array([0, 1.0, 0]),
                rng.normal(size=3)]
        for k, ax in enumerate(axes):
            link = f"l{i}_{k}"
            out.append(f'<link name="{link}">{_inertial(rng)}</link>')
            o = (f'<origin xyz="{0.3 * sx} {0.2 * sy} 0" rpy="0 0 0"/>' if k == 0 else
                 '<origin xyz="0 0.05 -0.25" rpy="0 0 0"/>' if k in (1, 2) else None)
            jtype = "prismatic" if (i == 3 and k == 3) else "revolute"
            joint(f"j{i}_{k}", jtype, parent, link, ax, origin=o)
            parent = link
        out.append(f'<link name="f{i}">{_inertial(rng)}</link>')  # a fixed link
        joint(f"fx{i}", "fixed", parent, f"f{i}", [1, 0, 0])
        wheel = f"wheel{i}"
        out.append(f'<link name="{wheel}">{_inertial(rng)}<collision>'
                   '<origin xyz="0 0 0.01" rpy="0 0 0"/><geometry>'
                   '<cylinder radius="0.1" length="0.04"/></geometry></collision></link>')
        wtype = "continuous" if i % 2 else "revolute"
        joint(f"w{i}", wtype, f"f{i}", wheel, [0, 0, 1], limit=False,
              origin='<origin xyz="0 0 -0.1" rpy="1.5707963267948966 0 0"/>')
    out.append(f'<link name="torso">{_inertial(rng)}</link>')
    joint("torso_yaw", "revolute", "base", "torso", [0, 0, 1])
    parent = "torso"
    for k in range(6):
        link = f"a{k}"
        out.append(f'<link name="{link}">{_inertial(rng)}</link>')
        joint(f"ja{k}", "revolute", parent, link, rng.normal(size=3))
        parent = link
    out.append('<link name="sensor"/>')
    joint("sensor_joint", "revolute", "torso", "sensor", [0, 1, 0])
    out.append("</robot>")
    return "\n".join(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_urdf_round_trip(tmp_path, seed):
    path = tmp_path / "randbot.urdf"
    path.write_text(random_urdf(seed))
    mapping = parse_mapping({"lock": ["sensor_joint"], "q0": {"torso_yaw": 0.3},
                             "passive": ["j0_3"],
                             "limbs": [{"name": f"leg{i}", "end": f"wheel{i}"}
                                       for i in range(4)]
                             + [{"name": "arm", "kind": "arm", "end": "a5"}]})
    res = import_urdf(path, mapping)
    assert [lb.kind for lb in res.limbs] == ["leg"] * 4 + ["arm"]
    desc = parse_description(res.data)
    assert [lb.joints[-1].role for lb in desc.legs] == ["wheel"] * 4  # both wheel forms
    assert all(lb.end.radius == pytest.approx(0.1) for lb in desc.legs)
    assert desc.limbs[3].joints[3].type == "prismatic"
    assert [j.role for j in desc.limbs[0].joints] == ["active"] * 3 + ["passive", "wheel"]
    # with the sensor locked, torso_yaw carries the arm only: the arm's first joint
    assert "sensor_joint" in res.locked and "torso_yaw" not in res.locked
    assert desc.arms[0].joints[0].name == "torso_yaw" and desc.arms[0].joints[0].q0 == 0.3
    err = roundtrip_errors(path, res)
    assert max(err.values()) < TOL, err
    # the written TOML reads back to the same description
    (tmp_path / "d.toml").write_text(description_toml(res.data))
    assert load_description(tmp_path / "d.toml").limbs == desc.limbs


def test_tree_joint_locked_by_inference(tmp_path):
    """Without limbs in the mapping: torso_yaw carries the arm and the sensor joint (a tree)
    and is locked, saying so; the sensor becomes a one-joint arm."""
    path = tmp_path / "randbot.urdf"
    path.write_text(random_urdf(3))
    res = import_urdf(path)
    assert "torso_yaw" in res.locked
    assert any("torso_yaw" in note and "tree" in note for note in res.notes.values())
    assert sorted(lb.kind for lb in res.limbs) == ["arm", "arm"] + ["leg"] * 4
    err = roundtrip_errors(path, res)
    assert max(err.values()) < TOL, err


def test_bad_inputs(tmp_path):
    path = tmp_path / "randbot.urdf"
    path.write_text(random_urdf(0))
    with pytest.raises(DescriptionError, match="tree"):
        import_urdf(path, parse_mapping({"limbs": [{"end": "a5"}, {"end": "sensor"}]}))
    with pytest.raises(DescriptionError, match="on no limb and not locked"):
        import_urdf(path, parse_mapping({"limbs": [{"end": "wheel0", "kind": "leg"}]}))
    with pytest.raises(DescriptionError, match="'nope' is not a moving joint"):
        import_urdf(path, parse_mapping({"lock": ["nope"]}))
    with pytest.raises(DescriptionError, match="limbs\\[0\\].end.*'nolink'"):
        import_urdf(path, parse_mapping({"limbs": [{"end": "nolink"}]}))
    with pytest.raises(DescriptionError, match="srdf_state"):
        parse_mapping({"srdf": "x.srdf"})
    with pytest.raises(DescriptionError, match="limbs\\[0\\].*unknown.*'ends'|ends"):
        parse_mapping({"limbs": [{"end": "a5", "ends": "x"}]})
    with pytest.raises(DescriptionError, match="end_kind.*needs a wheel"):
        import_urdf(path, parse_mapping({
            "lock": ["sensor_joint"],
            "limbs": [{"name": f"leg{i}", "end": f"wheel{i}"} for i in range(4)]
            + [{"name": "arm", "kind": "arm", "end": "a5", "end_kind": "lockable_wheel"}]}))
    # no mapping: an inference's error names the URDF
    (tmp_path / "nowheel.urdf").write_text(
        "<robot name='r'><link name='b'><inertial><mass value='1'/></inertial></link>"
        "<link name='c'/><joint name='j' type='continuous'><parent link='b'/>"
        "<child link='c'/><axis xyz='0 0 1'/></joint></robot>")
    with pytest.raises(DescriptionError, match="nowheel.urdf.*no collision cylinder.*wheels"):
        import_urdf(tmp_path / "nowheel.urdf")
    res = import_urdf(tmp_path / "nowheel.urdf", parse_mapping({"wheels": []}))
    assert res.data["limbs"][0]["end"]["kind"] == "foot"
    (tmp_path / "bad.urdf").write_text("<robot><link name='a'/><joint name='j' "
                                       "type='floating'><parent link='a'/><child link='a'/>"
                                       "</joint></robot>")
    with pytest.raises(DescriptionError, match="joint\\[j\\].type.*'floating'"):
        import_urdf(tmp_path / "bad.urdf")
    (tmp_path / "bad2.urdf").write_text("<robot><link")
    with pytest.raises(DescriptionError, match="XML"):
        import_urdf(tmp_path / "bad2.urdf")


def test_cli_import_urdf(tmp_path, capsys):
    path = tmp_path / "randbot.urdf"
    path.write_text(random_urdf(1))
    out = tmp_path / "randbot.toml"
    assert main(["import-urdf", str(path), "--out", str(out)]) == 0
    assert "torso_yaw" in capsys.readouterr().out
    assert load_description(out).name == "randbot"
    assert main(["import-urdf", str(path), "--out", str(out)]) == 2  # exists: refused
    assert main(["import-urdf", str(path), "--out", str(out), "--force"]) == 0
    foreign = tmp_path / "mine.toml"
    foreign.write_text("name = 'mine'\n")
    assert main(["import-urdf", str(path), "--out", str(foreign), "--force"]) == 2
    assert foreign.read_text() == "name = 'mine'\n"


# --------------------------------------------------------------------------- real robots
SHIPPED = Path(__file__).resolve().parents[1] / "hybrid_qp" / "robot" / "robots"


@needs_erd
@pytest.mark.parametrize("robot,urdf", [
    ("centauro", "centauro_description/urdf/centauro.urdf"),
    ("anymal", "anymal_b_simple_description/robots/anymal.urdf"),
    ("solo12", "solo_description/robots/solo12.urdf"),
])
def test_real_robot_round_trip_and_shipped_file(robot, urdf):
    assert ERD is not None
    mapping = load_mapping(SHIPPED / "import" / f"{robot}.mapping.toml")
    res = import_urdf(ERD / urdf, mapping)
    err = roundtrip_errors(ERD / urdf, res)
    assert max(err.values()) < TOL, err
    # the shipped description is what benchmarks/import_robots.py writes today
    import_robots = bench_module("import_robots")
    assert (SHIPPED / f"{robot}.toml").read_text() == import_robots.generated_text(robot, ERD)


@needs_erd
@pytest.mark.parametrize("urdf", [
    "anymal_c_simple_description/urdf/anymal.urdf",   # not shipped: imported by inference
    "laikago_description/urdf/laikago.urdf",
    "z1_description/urdf/z1.urdf",                     # an arm alone: its one limb a "leg"
])
def test_more_example_robot_data_round_trips(urdf):
    assert ERD is not None
    res = import_urdf(ERD / urdf)
    err = roundtrip_errors(ERD / urdf, res, n=5)
    assert max(err.values()) < TOL, err


@needs_erd
def test_centauro_facts():
    assert ERD is not None
    desc = load_description("centauro")
    assert [lb.name for lb in desc.legs] == ["leg1", "leg2", "leg3", "leg4"]
    assert [len(lb.joints) for lb in desc.arms] == [6, 6]
    assert all(lb.end.radius == 0.124 for lb in desc.legs)
    assert all(lb.joints[-1].role == "wheel" for lb in desc.legs)
    srdf = read_srdf_state(ERD / "centauro_description/srdf/centauro.srdf", "homing_nominal")
    assert desc.legs[0].joints[2].q0 == srdf["knee_pitch_1"]
    om = pin.buildModelFromUrdf(str(ERD / "centauro_description/urdf/centauro.urdf"))
    assert desc.total_mass == pytest.approx(sum(i.mass for i in om.inertias), abs=1e-9)
