"""Models from URDF/SDFormat (`from_multibody`, issue 20): the shipped files of the rimless
wheel and the stool give the hand-written examples' polynomial models term by term, a box
file gives the box a user writes by hand, and bad files, bodies and joints are refused with
the element named."""

import math
import os

import numpy as np
import pytest
from own_robots import planar_box as hand_box

from contactsos import ModelError
from contactsos.embedded import model_to_json
from contactsos.examples import box_3d, planar_box, rimless_wheel, stool
from contactsos.examples.boxes import MODELS
from contactsos.multibody import from_multibody

WHEEL_FEET = {
    "foot_right": ("wheel", (0.3828125, 0, -0.923828125)),
    "foot_left": ("wheel", (-0.3828125, 0, -0.923828125)),
}


def _terms(model):
    """{path: {monomial: coefficient}} of every polynomial in a model's JSON form."""
    out = {}

    def walk(d, path):
        if (
            isinstance(d, list)
            and d
            and all(isinstance(t, list) and len(t) == 2 and isinstance(t[0], dict) for t in d)
        ):
            out[path] = {tuple(sorted(m.items())): c for m, c in d}
        elif isinstance(d, list):
            for i, x in enumerate(d):
                walk(x, f"{path}[{i}]")
        elif isinstance(d, dict):
            for k, x in d.items():
                walk(x, f"{path}.{k}")

    walk(model, "")
    return out


def _largest_difference(a, b) -> float:
    ta, tb = _terms(model_to_json(a)), _terms(model_to_json(b))
    assert set(ta) == set(tb)
    return max(
        (abs(ta[k].get(m, 0.0) - tb[k].get(m, 0.0)) for k in ta for m in set(ta[k]) | set(tb[k])),
        default=0.0,
    )


def test_the_wheel_file_is_the_rimless_wheel_example():
    w = from_multibody(
        os.path.join(MODELS, "rimless_wheel.urdf"), WHEEL_FEET, mu=1.0, mirror=["x", "theta"]
    )
    ex = rimless_wheel()
    assert _largest_difference(w, ex) == 0.0
    assert [x.get_name() for x in w.poly.x] == [x.get_name() for x in ex.poly.x]
    assert np.allclose(w.q0, ex.q0, atol=0) and w.mirror and w.ignore[0].get_name() == "x"


def test_the_stool_file_is_the_stool_example():
    r, h = 0.2, 0.36
    half = r * math.sqrt(3.0) / 2
    feet = {
        f"foot{i}": ("seat", (bx, by, -h))
        for i, (bx, by) in enumerate(((r, 0.0), (-r / 2, half), (-r / 2, -half)))
    }
    s = from_multibody(os.path.join(MODELS, "stool.urdf"), feet, mu=0.5, mirror=["y", "phi"])
    assert _largest_difference(s, stool()) <= 1e-9


def test_the_box_file_is_the_box_written_by_hand():
    assert _largest_difference(planar_box(), hand_box()) <= 1e-9


def test_the_3d_box_has_twelve_states_and_four_3d_corners():
    b = box_3d()
    assert b.n == 6 and len(b.poly.x) == 13 and [c.dim for c in b.contacts] == [2] * 4
    assert {x.get_name() for x in b.ignore} == {"x", "y"}
    assert b.q0[2] == pytest.approx(0.1)  # lowered onto its corners


def test_a_plant_or_a_string_is_taken_as_well_as_a_file():
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    path = os.path.join(MODELS, "rimless_wheel.urdf")
    with open(path) as fh:
        text = fh.read()
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(path)
    plant.Finalize()
    ref = from_multibody(path, WHEEL_FEET, mu=1.0)
    for source in (text, plant):
        assert _largest_difference(from_multibody(source, WHEEL_FEET, mu=1.0), ref) == 0.0


BALL = """<robot name="r"><link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0"
ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link><joint name="j" type="floating"><parent
link="world"/><child link="a"/></joint></robot>"""


@pytest.mark.parametrize(
    "source, contacts, message",
    [
        ("<robot name='r'><link name='a'></robot>", {"p": ("a", (0, 0, 0))}, "does not parse"),
        ("no_such_file.urdf", {"p": ("a", (0, 0, 0))}, "no file"),
        (BALL, {"p": ("a", (0, 0, 0))}, "floating base as prismatic and revolute"),
        (os.path.join(MODELS, "planar_box.urdf"), {"p": ("lid", (0, 0, 0))}, "body 'lid'"),
        (os.path.join(MODELS, "planar_box.urdf"), {"p": ("box", (0, 0))}, "(x, y, z)"),
        (os.path.join(MODELS, "planar_box.urdf"), {}, "contacts="),
    ],
)
def test_bad_models_are_refused_with_the_element_named(source, contacts, message):
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(")", r"\)")):
        from_multibody(source, contacts)


def test_an_unknown_coordinate_in_mirror_or_rest_is_named():
    corners = {"c": ("box", (0.2, 0.0, -0.3))}
    path = os.path.join(MODELS, "planar_box.urdf")
    with pytest.raises(ModelError, match="'psi'"):
        from_multibody(path, corners, mirror=["psi"])
    with pytest.raises(ModelError, match="'height'"):
        from_multibody(path, corners, rest={"height": 0.3})


COLLISION_BOX = """<?xml version="1.0"?>
<robot name="cbox">
  <link name="carriage_x"/>
  <link name="carriage_z"/>
  <link name="box">
    <inertial><mass value="1.0"/><inertia ixx="0.043333333333333335" ixy="0" ixz="0"
      iyy="0.043333333333333335" iyz="0" izz="0.043333333333333335"/></inertial>
    <collision><geometry>GEOMETRY</geometry>
      <drake:proximity_properties xmlns:drake="http://drake.mit.edu">
        <drake:mu_static value="0.7"/><drake:mu_dynamic value="0.7"/>
      </drake:proximity_properties></collision>
  </link>
  <joint name="x" type="prismatic"><parent link="world"/><child link="carriage_x"/>
    <axis xyz="1 0 0"/><limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/></joint>
  <joint name="z" type="prismatic"><parent link="carriage_x"/><child link="carriage_z"/>
    <axis xyz="0 0 1"/><limit lower="-1e9" upper="1e9" effort="0" velocity="1e9"/></joint>
  <joint name="theta" type="continuous"><parent link="carriage_z"/><child link="box"/>
    <axis xyz="0 -1 0"/></joint>
</robot>"""


def test_collision_boxes_give_their_corners_and_the_file_s_friction():
    box = from_multibody(
        COLLISION_BOX.replace("GEOMETRY", '<box size="0.4 0.1 0.6"/>'), "collision"
    )
    assert len(box.contacts) == 4  # 8 corners, 4 distinct in the x–z plane
    assert [c.mu for c in box.contacts] == [0.7] * 4
    assert box.q0[1] == pytest.approx(0.3)
    gaps = sorted(box.gaps(box.q0))
    assert gaps[:2] == pytest.approx([0.0, 0.0]) and gaps[2:] == pytest.approx([0.6, 0.6])
    assert [
        c.mu
        for c in from_multibody(
            COLLISION_BOX.replace("GEOMETRY", '<box size="0.4 0.1 0.6"/>'), "collision", mu=0.2
        ).contacts
    ] == [0.2] * 4


def test_a_collision_shape_without_corners_is_refused():
    with pytest.raises(ModelError, match="Cylinder"):
        from_multibody(
            COLLISION_BOX.replace("GEOMETRY", '<cylinder radius="0.1" length="0.6"/>'), "collision"
        )
