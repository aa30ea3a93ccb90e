"""The hole block's contact with a peg at the foot of the chamfer.

A peg whose edge comes down the chamfer reaches the opening's face with its
edge a few hundredths of a millimetre into the wall (contacts are soft). The
block must push it inwards there: a contact normal pointing up would be a
ledge the block does not have (the wall box's top face of a block built of
boxes, which held the peg up for milliseconds at the full insertion speed).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from cmpx.config import default_conf
from cmpx.sim import scene as sc
from cmpx.sim.collision_bits import COLLIDE_ENV, COLLIDE_TOOL
from cmpx.sim.robots import new_spec

TASK = default_conf().task


def block_with_peg(peg_pos) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The scene's hole block at the origin and a free square peg whose centre is
    at ``peg_pos`` in the hole's frame (the table at z = 0).  A free joint, not a
    mocap body: MuJoCo does not collide two bodies that are both static."""
    spec = new_spec(0.001)
    spec.option.gravity = [0.0, 0.0, 0.0]
    sc.add_hole(spec, TASK, (0.0, 0.0))
    spec.body(sc.HOLE_BODY).pos = [0.0, 0.0, 0.0]
    peg = spec.worldbody.add_body(name="feeler", pos=list(peg_pos))
    peg.add_freejoint()
    half = TASK.peg_size / 2
    peg.add_geom(name="feeler", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, 0.02],
                 contype=COLLIDE_TOOL, conaffinity=COLLIDE_ENV)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def wall_contacts(model, data):
    """(geom name, normal from peg to wall) of every contact of the feeler."""
    feeler = model.geom("feeler").id
    out = []
    for con in data.contact[: data.ncon]:
        if feeler in con.geom:
            other = con.geom[1] if con.geom[0] == feeler else con.geom[0]
            sign = 1.0 if con.geom[0] == feeler else -1.0
            out.append((model.geom(other).name, sign * np.array(con.frame[:3])))
    return out


@pytest.mark.parametrize("axis, sign", [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)])
@pytest.mark.parametrize("below", [0.00001, 0.0001])
def test_peg_at_the_chamfers_foot_is_pushed_inwards(axis, sign, below):
    b, a = sc.block_half_widths(TASK)
    into = 5e-5  # the peg's face 0.05 mm into the wall
    pos = np.zeros(3)
    pos[axis] = sign * (a + into - TASK.peg_size / 2)
    # the peg's bottom `below` under the chamfer's foot (z = depth - chamfer)
    pos[2] = TASK.hole_depth - TASK.chamfer - below + 0.02
    model, data = block_with_peg(pos)
    contacts = wall_contacts(model, data)
    assert contacts, "the peg 0.05 mm into the wall must touch it"
    for name, normal in contacts:
        # From the peg to the wall: along the wall's outward axis (or the
        # chamfer's 45 deg), never vertical.
        assert abs(normal[2]) < 0.75, (name, normal)
        assert sign * normal[axis] > 0.7, (name, normal)


def test_peg_inside_the_opening_touches_nothing():
    model, data = block_with_peg([0.0, 0.0, TASK.hole_depth / 2 + 0.02 - 0.01])
    assert wall_contacts(model, data) == []


def test_wall_section_is_the_chamfered_profile():
    b, a = sc.block_half_widths(TASK)
    c, D = TASK.chamfer, TASK.hole_depth
    np.testing.assert_allclose(sc.wall_section(TASK),
                               [(a, 0), (b, 0), (b, D), (a + c, D), (a, D - c)])
    flat = sc.wall_section(dataclasses.replace(TASK, chamfer=0.0))
    np.testing.assert_allclose(flat, [(a, 0), (b, 0), (b, D), (a, D)])
