"""Constraint rows (hybrid_qp/control/rows/): listed rows, the switches they replace, new kinds.

A row kind registered here, from the test module, and named in a formulation dict must be
stacked into the QP and hold at the solution; the built-in kinds listed by name must give
exactly the QP the ``[qp]`` switches give.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest
from control_problems import PHASES, qp_config, random_problem, silo4_partitions

from hybrid_qp.config import Fields, read_toml
from hybrid_qp.control import base as control_base
from hybrid_qp.control import make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.formulation import formulation_path, parse_formulation
from hybrid_qp.control.pinv import PinvController
from hybrid_qp.control.rows import (
    Bounds,
    ConstraintRow,
    Inequality,
    JointPositionRow,
    JointVelocityRow,
    RowContext,
    RowLayout,
    RowStep,
    TipOverRow,
    register_row,
    row_kinds,
)
from hybrid_qp.control.rows import base as rows_base
from hybrid_qp.exceptions import FormulationError, HybridQPError
from hybrid_qp.partition import PartitionedSystem

SWITCHES = ("position_limits", "velocity_limits", "passive_limits", "tip_over", "lambda_min",
            "tip_recovery", "limit_margin")


@pytest.fixture(scope="module")
def parts(silo4_model):
    return silo4_partitions(silo4_model)


@pytest.fixture
def fresh_registry(monkeypatch):
    """Row registrations made by a test are dropped after it."""
    monkeypatch.setattr(rows_base, "_ROWS", dict(rows_base._ROWS))


def _with_rows(base: str, rows: list[dict]) -> dict:
    """The formulation file ``base`` as a dict, its row switches replaced by ``rows``."""
    data = copy.deepcopy(read_toml(formulation_path(base)))
    qp = data.setdefault("qp", {})
    for key in SWITCHES:
        qp.pop(key, None)
    qp["rows"] = rows
    return data


def _same_qp(a, b) -> None:
    pa, pb = a.problem, b.problem
    for name in ("P", "q", "A", "b", "G", "h", "lb", "ub"):
        x, y = getattr(pa, name), getattr(pb, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.row_names == b.row_names and a.bound_names == b.bound_names


# ---------------------------------------------------------------- the switches as rows
def test_switches_map_onto_the_built_in_rows_in_stacking_order():
    qp = qp_config("qpsolvers:daqp", inequalities=True, slack=True).qp
    qp = dataclasses.replace(qp, lambda_min=0.05, tip_recovery=3.0, limit_margin=0.01)
    assert qp.constraint_rows() == (
        JointVelocityRow("actuated"), JointVelocityRow("wheel"), JointPositionRow("actuated", 0.01),
        JointVelocityRow("passive"), JointPositionRow("passive", 0.01), TipOverRow(0.05, 3.0))
    assert qp_config("qpsolvers:daqp", inequalities=False, slack=True).qp.constraint_rows() == ()


def test_listed_rows_give_exactly_the_qp_of_the_switches(silo4_model, parts):
    rows = [{"kind": "joint_velocity", "joints": "actuated"},
            {"kind": "joint_velocity", "joints": "wheel"},
            {"kind": "joint_position", "joints": "actuated", "margin": 0.01},
            {"kind": "joint_velocity", "joints": "passive"},
            {"kind": "joint_position", "joints": "passive", "margin": 0.01},
            {"kind": "tip_over", "lambda_min": 0.05, "recovery": 3.0}]
    listed = make_controller(silo4_model, parse_formulation(_with_rows("qp_qpsolvers_daqp", rows)))
    cfg = qp_config("qpsolvers:daqp", inequalities=True, slack=True, base="qp_qpsolvers_daqp")
    cfg = dataclasses.replace(cfg, solver_options={}, qp=dataclasses.replace(
        cfg.qp, lambda_min=0.05, tip_recovery=3.0, limit_margin=0.01))
    switched = make_controller(silo4_model, cfg)
    rng = np.random.default_rng(3)
    for i in range(24):
        mode, phase = PHASES[i % len(PHASES)]
        pb = random_problem(silo4_model, parts, rng, mode, phase, spread=0.9)
        _same_qp(listed.build(pb)[0], switched.build(pb)[0])


def test_an_empty_row_list_is_the_equality_only_qp(silo4_model, parts):
    data = _with_rows("qp_equality_only", [])
    ctrl = make_controller(silo4_model, parse_formulation(data))
    ref = make_controller(silo4_model, parse_formulation(read_toml(
        formulation_path("qp_equality_only"))))
    pb = random_problem(silo4_model, parts, np.random.default_rng(0), "walking", "leg2")
    built = ctrl.build(pb)[0]
    assert built.problem.G is None and built.row_names == []
    _same_qp(built, ref.build(pb)[0])


def test_earlier_bound_rows_take_priority(silo4_model, parts):
    """A joint beyond its upper limit: velocity first, it moves back at the velocity limit;
    position first, it moves back onto the limit in one step (beyond its velocity limit)."""
    m = silo4_model
    pb = random_problem(m, parts, np.random.default_rng(1), "rolling", "rolling", spread=0.05)
    j = int(pb.system.joints_of(pb.system.part.act[:1])[0])
    q = pb.qj.copy()
    q[j] = m.upper[j] + 0.5
    pb = ControlProblem(PartitionedSystem.build(m, pb.system.part, q, pb.R_world_B), pb.Y_rate,
                        pb.E, q, pb.R_world_B, pb.contact_legs, pb.dt)
    v, back = m.velocity[j], (m.upper[j] - q[j]) / pb.dt
    assert back < -v  # the step back to the limit would exceed the velocity limit
    vel = {"kind": "joint_velocity", "joints": "actuated"}
    pos = {"kind": "joint_position", "joints": "actuated"}
    for rows, bounds in (([vel, pos], (-v, -v)), ([pos, vel], (back, back))):
        prob = make_controller(m, parse_formulation(_with_rows("qp_equality_only", rows))
                               ).build(pb)[0].problem
        assert (prob.lb[0], prob.ub[0]) == bounds, rows


# ---------------------------------------------------------------- errors
def test_unknown_row_kind_lists_the_registered_ones():
    with pytest.raises(FormulationError) as e:
        parse_formulation(_with_rows("qp_qpsolvers_daqp", [{"kind": "tip_ovr"}]), "f.toml")
    assert e.value.field == "qp.rows[0].kind" and e.value.source == "f.toml"
    assert all(k in str(e.value) for k in ("joint_position", "joint_velocity", "tip_over"))


def test_a_row_switch_with_listed_rows_is_an_error_naming_the_field():
    data = _with_rows("qp_qpsolvers_daqp", [{"kind": "tip_over"}])
    data["qp"]["tip_over"] = True
    with pytest.raises(FormulationError) as e:
        parse_formulation(data, "f.toml")
    assert (e.value.source, e.value.field) == ("f.toml", "qp.tip_over")
    cfg = parse_formulation(_with_rows("qp_qpsolvers_daqp", [{"kind": "tip_over"}]))
    with pytest.raises(FormulationError) as e:
        dataclasses.replace(cfg.qp, velocity_limits=False)
    assert e.value.field == "qp.velocity_limits"


@pytest.mark.parametrize("row, field", [
    ({"kind": "tip_over", "lambda_min": 1.5}, "qp.rows[0].lambda_min"),
    ({"kind": "joint_position", "margin": -0.1}, "qp.rows[0].margin"),
    ({"kind": "joint_velocity", "joints": "all"}, "qp.rows[0].joints"),
    ({"kind": "joint_position", "joints": "wheel"}, "qp.rows[0].joints"),
    ({"kind": "tip_over", "lambda": 0.1}, "qp.rows[0].lambda"),
    ({"lambda_min": 0.1}, "qp.rows[0].kind"),
])
def test_bad_row_options_name_the_file_and_the_field(row, field):
    with pytest.raises(FormulationError) as e:
        parse_formulation(_with_rows("qp_qpsolvers_daqp", [row]), "f.toml")
    assert (e.value.source, e.value.field) == ("f.toml", field)


# ---------------------------------------------------------------- a new row kind
@dataclass(frozen=True)
class ActuatedSumRow(ConstraintRow):
    """``sum(X_act) <= limit``: an inequality row the package does not ship."""

    limit: float

    @classmethod
    def from_options(cls, f: Fields) -> ActuatedSumRow:
        return cls(limit=f.float("limit"))

    def numeric(self, ctx: RowContext) -> RowStep:
        n_a = ctx.problem.system.part.n_a
        layout = RowLayout(1, (("limit", (1, 1)), ("n_a", (n_a, 1))))
        return RowStep(layout, {"limit": np.array([self.limit]), "n_a": np.ones(n_a)},
                       ["actuated_sum"])

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Inequality:
        ones = p["n_a"]
        return Inequality(ca.dot(ones, X[:ones.shape[0]]), p["limit"])


@dataclass(frozen=True)
class FirstRateRow(ConstraintRow):
    """``|X_act[0]| <= cap``: a bound row the package does not ship."""

    cap: float

    @classmethod
    def from_options(cls, f: Fields) -> FirstRateRow:
        return cls(cap=f.float("cap", min=0.0))

    def numeric(self, ctx: RowContext) -> RowStep:
        return RowStep(RowLayout(1, (("cap", (1, 1)),), (0,)), {"cap": np.array([self.cap])},
                       ["first_rate"])

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Bounds:
        return Bounds(layout.columns, -p["cap"], p["cap"])


def test_a_row_kind_registered_here_is_stacked_and_holds(silo4_model, parts, fresh_registry):
    register_row("actuated_sum", ActuatedSumRow)
    register_row("first_rate", FirstRateRow)
    assert {"actuated_sum", "first_rate"} <= set(row_kinds())
    m = silo4_model
    pb = random_problem(m, parts, np.random.default_rng(7), "rolling", "rolling", rate=0.2)
    ref = PinvController(m, parse_formulation(
        read_toml(formulation_path("paper_pinv")) | {"pinv": {"unknown_estimate": "current"}}))
    r0 = ref.step(pb)
    total, first = float(np.sum(r0.x_act)), float(r0.x_act[0])
    assert abs(total) > 1e-3 and abs(first) > 1e-3
    limit, cap = total - 0.5 * abs(total), 0.5 * abs(first)  # both cut the unconstrained step
    cfg = parse_formulation(_with_rows("qp_qpsolvers_daqp", [  # slack: the desired gives way
        {"kind": "actuated_sum", "limit": limit}, {"kind": "first_rate", "cap": cap}]))
    assert cfg.qp.constraint_rows() == (ActuatedSumRow(limit), FirstRateRow(cap))
    ctrl = make_controller(m, cfg)
    built = ctrl.build(pb)[0]
    assert built.row_names == ["actuated_sum"] and built.problem.G.shape[0] == 1
    assert (built.problem.lb[0], built.problem.ub[0]) == (-cap, cap)
    assert built.bound_names[0] == "first_rate"
    r = ctrl.step(pb)
    assert r.status == "solved" and not r.fallback
    assert np.sum(r.x_act) <= limit + 1e-9 and abs(r.x_act[0]) <= cap + 1e-9
    assert "actuated_sum" in r.active and any(a.startswith("first_rate:") for a in r.active)
    assert r.extras["slack_max"] > 1e-6  # the desired motion gave way (the L1 slack)


# ---------------------------------------------------------------- formulations by registry
def test_formulation_kinds_come_from_the_registry(silo4_model, monkeypatch):
    monkeypatch.setattr(control_base, "_REGISTRY", dict(control_base._REGISTRY))
    data = read_toml(formulation_path("paper_pinv")) | {"formulation": "pinv_again"}
    with pytest.raises(FormulationError) as e:
        parse_formulation(data, "f.toml")
    assert e.value.field == "formulation" and "pinv, qp" in str(e.value)
    control_base.register_formulation("pinv_again", PinvController)
    cfg = parse_formulation(data, "f.toml")
    assert isinstance(make_controller(silo4_model, cfg), PinvController)


@dataclass(frozen=True)
class SquaredRow(ConstraintRow):
    """``X_0^2 <= 1``: not linear, so not a row of a QP."""

    @classmethod
    def from_options(cls, f: Fields) -> SquaredRow:
        return cls()

    def numeric(self, ctx: RowContext) -> RowStep:
        return RowStep(RowLayout(1), {}, ["squared"])

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Inequality:
        return Inequality(X[0] ** 2, ca.SX(1.0))


def test_a_row_not_of_its_form_is_refused_when_stacked(silo4_model, parts, fresh_registry):
    register_row("squared", SquaredRow)
    ctrl = make_controller(silo4_model, parse_formulation(_with_rows(
        "qp_equality_only", [{"kind": "squared"}])))
    pb = random_problem(silo4_model, parts, np.random.default_rng(0), "rolling", "rolling")
    with pytest.raises(HybridQPError, match="SquaredRow: an inequality is 1 expressions linear"):
        ctrl.build(pb)
