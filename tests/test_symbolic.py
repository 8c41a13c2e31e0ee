"""CasADi twin (robot/symbolic.py) against Pinocchio (robot/model.py, kinematics.py)."""

from __future__ import annotations

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from hybrid_qp.cli import main
from hybrid_qp.exceptions import ConfigError
from hybrid_qp.kinematics import leg_equation
from hybrid_qp.robot.symbolic import (
    FUNCTION_NAMES,
    codegen,
    equations_text,
    select_limb,
    symbolic_model,
)

N_CONFIGS = 200


@pytest.fixture(scope="module")
def silo4_symbolic(silo4_model):
    return symbolic_model(silo4_model.description)


@pytest.fixture(scope="module")
def rover_symbolic(rover_model):
    return symbolic_model(rover_model.description)


@pytest.fixture(scope="module")
def hexapod_symbolic(hexapod_model):
    return symbolic_model(hexapod_model.description)


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_casadi_matches_pinocchio(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    limbs = request.getfixturevalue(f"{robot}_symbolic")
    assert [s.name for s in limbs] == [li.limb.name for li in model.limbs]
    rng = np.random.default_rng(20240601)
    Q = random_q(model, rng, N_CONFIGS)
    for i, (li, sl) in enumerate(zip(model.limbs, limbs)):
        chain = list(li.chain)
        assert sl.joints == tuple(model.joints[k].name for k in chain)
        sym = sl.evaluate_many(Q[:, chain])
        worst = {k: 0.0 for k in FUNCTION_NAMES}
        for n, qj in enumerate(Q):
            e = leg_equation(model, i, qj)
            ref = {"T_B_E": model.T_B_E(i, qj).homogeneous, "F": e.F, "G": e.G, "H": e.H,
                   "J": e.J}
            for k in FUNCTION_NAMES:
                assert sym[k][n].shape == ref[k].shape
                worst[k] = max(worst[k], float(np.abs(sym[k][n] - ref[k]).max()))
        for k, err in worst.items():
            assert err < 1e-9, f"{robot} {li.limb.name} {k}: max error {err:.3e}"


def test_evaluate_many_matches_evaluate(rover_symbolic):
    sl = rover_symbolic[-1]  # the arm
    rng = np.random.default_rng(3)
    Q = rng.uniform(-1.0, 1.0, size=(7, sl.n))
    many = sl.evaluate_many(Q)
    for n in range(7):
        one = sl.evaluate(Q[n])
        for k in FUNCTION_NAMES:
            np.testing.assert_array_equal(many[k][n], one[k])


def test_structure_of_expressions(silo4_symbolic, rover_symbolic):
    # Ad(T) has a structurally zero lower-left block, and T_B_E's last row is (0 0 0 1).
    for sl in silo4_symbolic + rover_symbolic:
        F = ca.sparsify(sl.expressions["F"])
        assert F[3:, :3].nnz() == 0
        T = ca.sparsify(sl.expressions["T_B_E"])
        assert T[3, :3].nnz() == 0 and float(ca.DM(T[3, 3])) == 1.0
        assert sl.G.size_out(0) == (6, sl.n) and sl.J.size_out(0) == (6, sl.n)
    # The locked middle fork of the rover is a variable of its chain.
    names = {sl.name: sl.joints for sl in rover_symbolic}
    assert names["lm"] == ("swing", "fork")
    assert names["arm"] == ("yaw", "shoulder", "elbow")


def test_equations_text_names_the_joints(silo4_symbolic):
    text = equations_text(silo4_symbolic[0])
    assert text.startswith("leg leg1: q = (shoulder, hip, knee, ankle, heel, sole)")
    for q in ("T_B_E (4x4) =", "F (6x6) =", "G (6x6) =", "cos(shoulder)", "sin(knee)"):
        assert q in text
    with pytest.raises(ConfigError, match="quantities"):
        equations_text(silo4_symbolic[0], ("K",))


def test_codegen_compiles_and_computes_the_same(tmp_path, rover_symbolic):
    sl = rover_symbolic[0]
    path = codegen(sl, tmp_path / "gen")
    assert path == tmp_path / "gen" / "lf_kinematics.c"
    assert path.is_file() and path.with_suffix(".h").is_file()
    text = path.read_text()
    for k in FUNCTION_NAMES:
        assert f"lf_{k}(" in text
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is needed to check the generated C code"
    obj = tmp_path / "lf.o"
    subprocess.run([gcc, "-c", "-Wall", str(path), "-o", str(obj)], check=True)
    assert obj.stat().st_size > 0
    lib = tmp_path / "liblf.so"
    subprocess.run([gcc, "-shared", "-fPIC", "-O1", str(path), "-o", str(lib)], check=True)
    q = np.array([0.3, -0.7])
    for k in ("T_B_E", "G"):
        ext = ca.external(f"lf_{k}", str(lib))
        np.testing.assert_allclose(np.asarray(ext(q)), sl.evaluate(q)[k], rtol=0, atol=1e-14)


def test_select_limb_by_name_and_index(rover_symbolic):
    assert select_limb(rover_symbolic, "rm").name == "rm"
    assert select_limb(rover_symbolic, "1").name == "lf"
    assert select_limb(rover_symbolic, "7").name == "arm"
    for bad in ("leg9", "0", "8", ""):
        with pytest.raises(ConfigError) as info:
            select_limb(rover_symbolic, bad)
        assert info.value.field == "leg"
        assert "1=lf" in str(info.value) and "7=arm" in str(info.value)


def test_cli_equations(tmp_path, capsys):
    assert main(["equations", "--robot", "rover", "--leg", "arm",
                 "--codegen", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "arm arm: q = (yaw, shoulder, elbow)" in out
    assert f"wrote {tmp_path / 'arm_kinematics.c'}" in out
    assert (tmp_path / "arm_kinematics.c").is_file()
    # T_B_E at q0 printed: the scoop tip at x = 0.3386 m, z = -0.09 m in B.
    assert "0.3386" in out and "-0.09" in out
    assert main(["equations", "--robot", "silo4", "--leg", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "leg" in err[0] and "1=leg1" in err[0] and "4=leg4" in err[0]
