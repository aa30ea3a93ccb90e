"""The collision groups of the models: which geoms may touch which.

MuJoCo tests two geoms for contact when the ``contype`` of either shares a bit
with the ``conaffinity`` of the other.  Every colliding geom of the scene is in
one group (its ``contype`` is the group's bit) and names the groups it touches
(its ``conaffinity``):

* :data:`COLLIDE_ENV` -- the floor, the table, the hole block and ``cmpx
  collide``'s obstacle; they touch the arm and the tool (not each other: they
  are static);
* :data:`COLLIDE_ARM` -- the arm's links; they touch the environment only, not
  each other (adjacent links overlap at their joints) nor the tool;
* :data:`COLLIDE_TOOL` -- the tool and the peg on the flange; they touch the
  environment only.

Every robot module, the scene and the tasks take the bits from here.
"""

#: The environment: floor, table, hole block, obstacle.
COLLIDE_ENV = 1
#: The arm's links.
COLLIDE_ARM = 2
#: The tool and the peg on the flange.
COLLIDE_TOOL = 4
