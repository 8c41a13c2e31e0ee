"""Robot descriptions (robot/description.py): shipped files and malformed inputs.

Every file in tests/bad_inputs/robots/ is one valid robot with one defect. Each case checks
that loading raises DescriptionError naming the file and the exact field, and that undoing
the defect (a text replacement) gives a description that loads, so the error is the one
intended and not an accident of the file.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from hybrid_qp.cli import main
from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.robot.description import (
    load_description,
    parse_description,
    robot_path,
    shipped_robots,
)

BAD = Path(__file__).parent / "bad_inputs" / "robots"

# file stem -> (field named in the error, words of the message, (defect, repair))
CASES: dict[str, tuple[str | None, str, tuple[str, str]]] = {
    "syntax_error": (None, "TOML syntax error", ("[0.4, 0.2, 0.1\n", "[0.4, 0.2, 0.1]\n")),
    "compliant_unknown_mode": ("limbs[0].joints[1].compliant[1]",
                               "unknown mode 'crawling'; modes: rolling, walking",
                               ('"crawling"', '"walking"')),
    "unknown_role": ("limbs[0].joints[1].role", "unknown value 'motorised'",
                     ('"motorised"', '"passive"')),
    "missing_limit": ("limbs[1].joints[0].lower", "missing required field",
                      ("upper = 30.0\nvelocity = 90.0",
                       "lower = -30.0\nupper = 30.0\nvelocity = 90.0")),
    "lower_above_upper": ("limbs[1].joints[0].lower", "lower limit 40 > upper limit 30",
                          ("lower = 40.0", "lower = 20.0")),
    "negative_mass": ("limbs[1].joints[1].mass", "must be >= 0.0", ("mass = -0.2", "mass = 0.2")),
    "dh_row_length": ("limbs[0].joints[1].dh", "expected 4 numbers, got 3",
                      ("[0.0, 0.3, 0.0]", "[0.0, 0.0, 0.3, 0.0]")),
    "unknown_field": ("limbs[1].joints[0].stiffness", "unknown field",
                      ("stiffness = 3.0\n", "")),
    "nan_limit": ("limbs[0].joints[1].upper", "must be finite", ("upper = nan", "upper = 0.0")),
    "nan_in_dh": ("limbs[0].joints[1].dh[2]", "expected a finite number, got nan",
                  ("[0.0, 0.0, nan, 0.0]", "[0.0, 0.0, 0.3, 0.0]")),
    "wheel_not_last": ("limbs[1].joints[0].role", "must be the last joint",
                       ('name = "spin"\nrole = "wheel"', 'name = "spin"\nrole = "active"')),
    "wheel_end_without_wheel_joint": ("limbs[0].end.kind", "needs a last joint with role 'wheel'",
                                      ('kind = "wheel"\nradius = 0.05\n\n[[limbs]]\nname = "leg2"',
                                       'kind = "foot"\n\n[[limbs]]\nname = "leg2"')),
    "unknown_template": ("limbs[2].template", "unknown template 'insect_leg'",
                         ('template = "insect_leg"\nmount = { xyz = [0.0, -0.1, 0.0] }\n',
                          'mount = { xyz = [0.0, -0.1, 0.0] }\n'
                          '[[limbs.joints]]\nname = "j"\nrole = "active"\n'
                          'dh = [0.0, 0.0, 0.1, 0.0]\nlower = -1.0\nupper = 1.0\n'
                          'velocity = 1.0\n[limbs.end]\nkind = "foot"\n')),
    "duplicate_limb": ("limbs[1].name", "duplicate limb name 'leg1'",
                       ('name = "leg1"\nkind = "leg"\nmount = { xyz = [-0.2',
                        'name = "leg2"\nkind = "leg"\nmount = { xyz = [-0.2')),
    "negative_radius": ("limbs[1].end.radius", "must be > 0.0",
                        ("radius = -0.05", "radius = 0.05")),
    "wheel_one_limit": ("limbs[1].joints[1].lower", "missing required field",
                        ("upper = 720.0\n", "")),
    "bad_name": ("limbs[1].name", "invalid name 'leg/2'", ('"leg/2"', '"leg2"')),
    "q0_outside_limits": ("limbs[0].joints[1].q0", "nominal value 30 outside [-90, 0]",
                          ("q0 = 30.0", "q0 = -30.0")),
    "zero_velocity": ("limbs[1].joints[1].velocity", "must be > 0.0",
                      ("velocity = 0.0", "velocity = 360.0")),
    "missing_body_mass": ("body.mass", "missing required field",
                          ("[body]\n", "[body]\nmass = 10.0\n")),
    "unknown_angle_unit": ("angle_unit", "unknown value 'grad'", ('"grad"', '"deg"')),
    "arm_with_wheel_end": ("limbs[2].end.kind", "expected one of: hand",
                           ('velocity = 30.0\n[limbs.end]\nkind = "wheel"\nradius = 0.05\n',
                            'velocity = 30.0\n[limbs.end]\nkind = "hand"\n')),
    "template_bad_role": ("templates.leg.joints[1].role", "unknown value 'springy'",
                          ('"springy"', '"passive"')),
    "no_legs": ("limbs", "a robot needs at least one leg",
                ('[[limbs]]\nname = "arm"\n',
                 '[[limbs]]\nname = "leg"\nkind = "leg"\nmount = { xyz = [0.0, 0.0, 0.0] }\n'
                 '[[limbs.joints]]\nname = "j"\nrole = "active"\ndh = [0.0, 0.0, 0.1, 0.0]\n'
                 'lower = -1.0\nupper = 1.0\nvelocity = 1.0\n[limbs.end]\nkind = "foot"\n\n'
                 '[[limbs]]\nname = "arm"\n')),
}


def test_every_bad_file_has_a_case():
    assert sorted(p.stem for p in BAD.glob("*.toml")) == sorted(CASES)
    assert len(CASES) >= 12


@pytest.mark.parametrize("stem", sorted(CASES))
def test_bad_description_names_file_and_field(stem):
    field, words, (defect, repair) = CASES[stem]
    path = BAD / f"{stem}.toml"
    with pytest.raises(DescriptionError) as info:
        load_description(path)
    err = info.value
    msg = str(err)
    assert err.source == str(path)
    assert msg.startswith(f"{path}: ")
    assert words in msg
    assert err.field == field
    if field is not None:
        assert f"{path}: {field}: " in msg
    else:
        assert "line 9" in msg  # the TOML error says where
    # undo the defect: the file then loads
    text = path.read_text()
    assert text.count(defect) == 1, f"{stem}: defect text not unique"
    fixed = parse_description(tomllib.loads(text.replace(defect, repair)), path)
    assert fixed.name == "bad"


@pytest.mark.parametrize("stem", ["nan_limit", "unknown_role", "syntax_error"])
def test_cli_prints_one_line_and_returns_2(stem, capsys):
    path = BAD / f"{stem}.toml"
    assert main(["summary", "--robot", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("hybrid-qp summary: error: ") and str(path) in lines[0]
    field = CASES[stem][0]
    if field:
        assert field in lines[0]


def test_missing_file_and_unknown_robot(tmp_path):
    with pytest.raises(DescriptionError, match="file not found"):
        load_description(tmp_path / "nope.toml")
    with pytest.raises(DescriptionError) as info:
        load_description("no_such_robot")
    assert info.value.field == "robot" and "silo4" in str(info.value)


def test_shipped_robots_load():
    assert {"silo4", "rover"} <= set(shipped_robots())
    assert robot_path("rover").name == "rover.toml"
    silo = load_description("silo4")
    assert [lb.name for lb in silo.legs] == ["leg1", "leg2", "leg3", "leg4"] and not silo.arms
    # the template gives four identical legs
    assert len({lb.joints for lb in silo.limbs}) == 1 and len({lb.end for lb in silo.limbs}) == 1
    knee = silo.limbs[0].joints[2]
    assert knee.lower == pytest.approx(math.radians(-160.0), abs=1e-15)
    assert knee.velocity == pytest.approx(math.radians(90.0), abs=1e-15)
    assert knee.dh.a == 0.3  # lengths are not scaled by angle_unit
    wheel = silo.limbs[0].joints[-1]
    assert wheel.role == "wheel" and wheel.lower == -math.inf and wheel.upper == math.inf
    assert silo.total_mass == pytest.approx(30.0, abs=1e-12)
    rover = load_description("rover")
    assert [lb.name for lb in rover.legs] == ["lf", "lm", "lr", "rf", "rm", "rr"]
    assert [lb.name for lb in rover.arms] == ["arm"] and rover.arms[0].end.kind == "hand"
    assert {lb.end.radius for lb in rover.legs} == {0.065}
    assert all(lb.end.kind == "wheel" for lb in rover.legs)
    assert rover.limb("lf").mount_rpy == pytest.approx((-math.pi / 2, 0.0, 0.0), abs=1e-15)
    with pytest.raises(DescriptionError, match="no limb named 'x'"):
        rover.limb("x")


def test_parse_description_from_a_dict():
    d = parse_description({
        "name": "mini", "body": {"mass": 2.0, "size": [0.2, 0.1, 0.1]},
        "limbs": [{"name": "l", "kind": "leg", "mount": {"xyz": [0, 0, 0], "rpy": [0, 0, 1.0]},
                   "joints": [{"name": "j", "type": "prismatic", "role": "active",
                               "dh": [0.5, 0, 0, 0], "lower": -0.1, "upper": 0.2,
                               "velocity": 0.3}],
                   "end": {"kind": "foot"}}]})
    j = d.limbs[0].joints[0]
    assert d.source == "<dict>" and j.type == "prismatic"
    assert (j.lower, j.upper, j.velocity, j.q0) == (-0.1, 0.2, 0.3, pytest.approx(0.05))
    assert d.limbs[0].mount_rpy == (0.0, 0.0, 1.0) and j.dh.theta == 0.5
    with pytest.raises(DescriptionError) as info:
        parse_description({"name": "x", "body": {"mass": 1.0, "size": [1, 1, 1]},
                           "limbs": [{"name": "l", "kind": "leg", "mount": {"xyz": [0, 0]},
                                      "joints": [], "end": {"kind": "foot"}}]})
    assert info.value.field == "limbs[0].mount.xyz" and info.value.source == "<dict>"


def _mini(**top: object) -> dict:
    """A three-legged robot with an arm, plus ``top``-level fields."""
    def limb(name: str, kind: str = "leg") -> dict:
        return {"name": name, "kind": kind, "mount": {"xyz": [0, 0, 0]},
                "joints": [{"name": "j", "role": "active", "dh": [0, 0, 0.1, 0],
                            "lower": -1.0, "upper": 1.0, "velocity": 1.0}],
                "end": {"kind": "hand" if kind == "arm" else "foot"}}
    return {"name": "mini", "body": {"mass": 1.0, "size": [0.2, 0.1, 0.1]},
            "limbs": [limb("a"), limb("b"), limb("c"), limb("arm", "arm")], **top}


def test_gait_order_and_figure_legs():
    silo = load_description("silo4")
    assert silo.gait_order == ("leg1", "leg4", "leg2", "leg3")  # the paper's crawl order
    assert (silo.figures.cycle_leg, silo.figures.joints_leg) == ("leg2", "leg4")
    rover = load_description("rover")  # neither given: no order (a scenario takes the wave
    assert rover.gait_order is None    # gait of the nominal footholds), the last leg
    assert (rover.figures.cycle_leg, rover.figures.joints_leg) == ("rr", "rr")
    d = parse_description(_mini(gait_order=["c", "a", "b"],
                                figures={"cycle_leg": "a", "joints_leg": "b"}))
    assert d.gait_order == ("c", "a", "b")
    assert (d.figures.cycle_leg, d.figures.joints_leg) == ("a", "b")


@pytest.mark.parametrize(("top", "field", "words"), [
    ({"gait_order": []}, "gait_order", "the gait order is empty"),
    ({"gait_order": ["a", "b", "a"]}, "gait_order", "a leg appears twice"),
    ({"gait_order": ["a", "arm"]}, "gait_order[1]", "'arm' is not a leg; legs: a, b, c"),
    ({"gait_order": "a b c"}, "gait_order", "expected a list of strings"),
    ({"figures": {"cycle_leg": "d"}}, "figures.cycle_leg", "'d' is not a leg"),
    ({"figures": {"joints_leg": "arm"}}, "figures.joints_leg", "'arm' is not a leg"),
    ({"figures": {"leg": "a"}}, "figures.leg", "unknown field"),
])
def test_bad_gait_order_and_figure_legs(top, field, words):
    with pytest.raises(DescriptionError, match=words) as info:
        parse_description(_mini(**top), "mini.toml")
    assert (info.value.source, info.value.field) == ("mini.toml", field)
