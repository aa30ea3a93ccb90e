"""The robot for Foxglove's 3D panel: ``/scene`` (the geoms) and ``/tf`` (the bodies' poses).

Frames. Every simulation of a batch runs its own hole, so each hole has its
own copy of the scene's frames, named ``hole<k>/<body>`` (``hole3/lwr_link4``,
``hole3/tool``, ``hole3/hole``, ...), each a child of ``world`` (the robot
base frame, z up). The arms of a batch stand on the same base and reach for
their own hole blocks; the 3D panel's topic and frame settings pick one.

``/scene`` (``foxglove.SceneUpdate``), once per execution: it first deletes
every entity (holes that finished learning leave the picture), then adds the
world's geoms (the table, entity ``world``) and one entity per body of each
simulation, ``id`` = its frame name, ``frame_locked`` so it follows that
frame. A body's entity holds its geoms as primitives in
the body frame: boxes as cubes, cylinders as cylinders, spheres and
ellipsoids as spheres, capsules as a cylinder and two spheres, meshes as
triangle lists; planes (the floor) are left out, the panel draws its own grid.

``/tf`` (``foxglove.FrameTransforms``), one message per logged step holding
every body of every simulation of the batch: the world pose of each body,
computed from the logged joint positions q by ``mujoco.mj_kinematics`` on a
copy of the scene's model with that simulation's hole placed
(:func:`body_poses`), so the 1 kHz loop is not touched.

Encoding. The schemas and ``/scene`` come from ``foxglove-sdk``
(``foxglove.messages``). ``/tf`` is the bulk (every body at ``log.rate_hz``):
building one sdk object per transform costs 6-13 us, 10-20 % of a default
``cmpx learn``'s CPU time, so :class:`TransformEncoder` lets the sdk encode
each frame once with placeholder numbers and then writes the real doubles
into those bytes with numpy (protobuf's ``double`` is 8 little-endian bytes at
a fixed place once the field is present). Values that are exactly 0 are then
written explicitly, which protobuf parsers read as 0; the tests decode every
message with the protobuf classes of ``foxglove-schemas-protobuf``.
"""

from __future__ import annotations

import copy
import struct
from collections.abc import Sequence

import foxglove.messages as fm
import mujoco
import numpy as np

from cmpx.sim.scene import arm_indices, hole_body_id, hole_body_pos

#: The root frame: the world (robot base) frame of the scene.
WORLD_FRAME = "world"
TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"


def frame_name(hole: int, body: str) -> str:
    """The frame of ``body`` in the simulation of hole ``hole`` (``hole3/tool``)."""
    return f"hole{int(hole)}/{body}"


def schemas() -> dict[str, tuple[str, bytes]]:
    """Topic -> (schema name, protobuf ``FileDescriptorSet``) of ``/tf`` and ``/scene``."""
    out = {}
    for topic, cls in ((TF_TOPIC, fm.FrameTransforms), (SCENE_TOPIC, fm.SceneUpdate)):
        s = cls.get_schema()
        assert s.encoding == "protobuf", s.encoding
        out[topic] = (s.name, bytes(s.data))
    return out


def _timestamp(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=int(ns) // 1_000_000_000, nsec=int(ns) % 1_000_000_000)


def _pose(pos: Sequence[float], quat: Sequence[float]) -> fm.Pose:
    """A Foxglove pose from a MuJoCo position and quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat)
    return fm.Pose(position=fm.Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                   orientation=fm.Quaternion(x=x, y=y, z=z, w=w))


def _color(rgba: Sequence[float]) -> fm.Color:
    r, g, b, a = (float(v) for v in rgba)
    return fm.Color(r=r, g=g, b=b, a=a)


def geom_primitives(model: mujoco.MjModel, geom: int) -> dict[str, list]:
    """One geom as Foxglove primitives in its body's frame.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    geom : int
        The geom's id.

    Returns
    -------
    dict of str to list
        ``SceneEntity`` field (``cubes``, ``cylinders``, ``spheres``,
        ``triangles``) -> its primitives; empty for a plane or a height field.
        Sizes are full extents [m] (MuJoCo's are half-sizes and radii).
    """
    kind = int(model.geom_type[geom])
    size = model.geom_size[geom]
    pos, quat = model.geom_pos[geom], model.geom_quat[geom]
    color = _color(model.geom_rgba[geom])
    T = mujoco.mjtGeom  # noqa: N806
    if kind == int(T.mjGEOM_BOX):
        return {"cubes": [fm.CubePrimitive(pose=_pose(pos, quat), color=color,
                                           size=fm.Vector3(x=2 * size[0], y=2 * size[1],
                                                           z=2 * size[2]))]}
    if kind == int(T.mjGEOM_SPHERE):
        d = 2 * float(size[0])
        return {"spheres": [fm.SpherePrimitive(pose=_pose(pos, quat), color=color,
                                               size=fm.Vector3(x=d, y=d, z=d))]}
    if kind == int(T.mjGEOM_ELLIPSOID):
        return {"spheres": [fm.SpherePrimitive(pose=_pose(pos, quat), color=color,
                                               size=fm.Vector3(x=2 * size[0], y=2 * size[1],
                                                               z=2 * size[2]))]}
    if kind in (int(T.mjGEOM_CYLINDER), int(T.mjGEOM_CAPSULE)):
        r, h = float(size[0]), float(size[1])  # radius, half-length along the geom's z
        out: dict[str, list] = {"cylinders": [fm.CylinderPrimitive(
            pose=_pose(pos, quat), color=color, bottom_scale=1.0, top_scale=1.0,
            size=fm.Vector3(x=2 * r, y=2 * r, z=2 * h))]}
        if kind == int(T.mjGEOM_CAPSULE):
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, quat)
            axis = R.reshape(3, 3)[:, 2]
            out["spheres"] = [fm.SpherePrimitive(pose=_pose(pos + s * h * axis, quat),
                                                 color=color,
                                                 size=fm.Vector3(x=2 * r, y=2 * r, z=2 * r))
                              for s in (-1.0, 1.0)]
        return out
    if kind == int(T.mjGEOM_MESH):
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        verts = model.mesh_vert[v0:v0 + nv]
        faces = model.mesh_face[f0:f0 + nf]
        return {"triangles": [fm.TriangleListPrimitive(
            pose=_pose(pos, quat), color=color,
            points=[fm.Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in verts],
            indices=[int(i) for i in faces.reshape(-1)])]}
    return {}


def _entity(model: mujoco.MjModel, body: int, frame: str,
            stamp: fm.Timestamp) -> fm.SceneEntity | None:
    """The visible geoms (alpha > 0) of one body as an entity in ``frame``; None if none."""
    parts: dict[str, list] = {}
    for geom in np.flatnonzero(model.geom_bodyid == body):
        if model.geom_rgba[geom, 3] <= 0:
            continue
        for key, prims in geom_primitives(model, int(geom)).items():
            parts.setdefault(key, []).extend(prims)
    if not parts:
        return None
    return fm.SceneEntity(timestamp=stamp, frame_id=frame, id=frame, frame_locked=True,
                          lifetime=fm.Duration(sec=0, nsec=0), **parts)


def body_entities(model: mujoco.MjModel, hole: int, stamp_ns: int) -> list[fm.SceneEntity]:
    """The entities of one simulation: one per body (but the world) with visible geoms.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    hole : int
        The simulation's hole (the frames' prefix, :func:`frame_name`).
    stamp_ns : int
        The entities' timestamp [ns].

    Returns
    -------
    list of foxglove.messages.SceneEntity
        ``id`` and ``frame_id`` the body's frame, ``frame_locked``.
    """
    stamp = _timestamp(stamp_ns)
    entities = (_entity(model, b, frame_name(hole, model.body(b).name), stamp)
                for b in range(1, model.nbody))
    return [e for e in entities if e is not None]


def scene_update(model: mujoco.MjModel, holes: Sequence[int], stamp_ns: int) -> bytes:
    """The ``/scene`` message of one execution of a batch, encoded.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene.
    holes : sequence of int
        The batch's holes.
    stamp_ns : int
        The execution's start on the run clock [ns].

    Returns
    -------
    bytes
        A ``foxglove.SceneUpdate``: delete all, then the world's geoms (the
        table; entity ``world``) and every simulation's entities.
    """
    stamp = _timestamp(stamp_ns)
    world = _entity(model, 0, WORLD_FRAME, stamp)
    entities = [] if world is None else [world]
    entities += [e for h in holes for e in body_entities(model, int(h), stamp_ns)]
    msg = fm.SceneUpdate(deletions=[fm.SceneEntityDeletion(
        timestamp=stamp, type=fm.SceneEntityDeletionType.All, id="")], entities=entities)
    return bytes(msg.encode())


def body_poses(model: mujoco.MjModel, hole_xy, q: np.ndarray,
               placement=None) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every body along a logged joint trajectory (``mj_kinematics``).

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled scene; not changed (a copy places the hole).
    hole_xy : (2,) array_like
        The simulation's hole (x, y) [m].
    q : numpy.ndarray, shape (K, 7)
        The arm's joint positions at the logged steps [rad].
    placement : dict of int to (3,) array_like, optional
        The simulation's task bodies: body id -> its ``body_pos`` [m]; default
        the hole block at ``hole_xy``.

    Returns
    -------
    pos : numpy.ndarray, shape (K, nbody, 3)
        [m], world frame (row 0 the world body).
    quat : numpy.ndarray, shape (K, nbody, 4)
        (w, x, y, z).
    """
    m = copy.copy(model)
    if placement is None:
        placement = {hole_body_id(m): hole_body_pos(m, hole_xy)}
    for body, row in placement.items():
        m.body_pos[body] = row
    data = mujoco.MjData(m)
    qadr, _ = arm_indices(m)
    K = len(q)
    pos = np.empty((K, m.nbody, 3))
    quat = np.empty((K, m.nbody, 4))
    # Views bound once: each attribute access of MjData makes a new array (~1 us).
    qpos, xpos, xquat = data.qpos, data.xpos, data.xquat
    contiguous = np.array_equal(qadr, np.arange(qadr[0], qadr[0] + len(qadr)))
    target = qpos[qadr[0]:qadr[0] + len(qadr)] if contiguous else None
    for k in range(K):
        if target is not None:
            target[:] = q[k]
        else:
            qpos[qadr] = q[k]
        mujoco.mj_kinematics(m, data)
        pos[k] = xpos
        quat[k] = xquat
    return pos, quat


def _varint(n: int) -> bytes:
    """Protobuf's base-128 varint of a non-negative int (a length prefix)."""
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


#: Placeholders whose 8-byte patterns are found in the sdk's encoding of a frame:
#: translation x, y, z, then rotation x, y, z, w.
_PLACEHOLDERS = (1.0625, 2.125, 3.1875, 4.25, 5.3125, 6.375, 7.4375)
_FIELD_TRANSFORMS = b"\x0a"  # FrameTransforms.transforms: field 1, length-delimited


class TransformEncoder:
    """``foxglove.FrameTransforms`` messages of a fixed set of frames, many steps at once.

    Parameters
    ----------
    frames : sequence of str
        The child frames, each a child of :data:`WORLD_FRAME`, in the order of
        the poses given to :meth:`encode`.
    """

    def __init__(self, frames: Sequence[str]):
        self.frames = list(frames)
        tx, ty, tz, qx, qy, qz, qw = _PLACEHOLDERS
        self._frames: list[bytes] = []  # each frame's encoding without its timestamp
        self._doubles: list[np.ndarray] = []  # where its 7 doubles' 56 bytes are in it
        for name in self.frames:
            raw = bytes(fm.FrameTransform(
                parent_frame_id=WORLD_FRAME, child_frame_id=name,
                translation=fm.Vector3(x=tx, y=ty, z=tz),
                rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw)).encode())
            where = []
            for value in _PLACEHOLDERS:
                pattern = struct.pack("<d", value)
                at = raw.find(pattern)
                assert at >= 0 and raw.find(pattern, at + 1) < 0, (name, value)
                where.append(at + np.arange(8))
            self._frames.append(raw)
            self._doubles.append(np.concatenate(where))
        self._layouts: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def encode(self, stamps_ns: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> list[bytes]:
        """One message per step.

        Parameters
        ----------
        stamps_ns : numpy.ndarray, shape (K,), int
            Each step's time [ns], every transform's timestamp.
        pos : numpy.ndarray, shape (K, J, 3)
            The frames' positions in the world [m].
        quat : numpy.ndarray, shape (K, J, 4)
            Their orientations (w, x, y, z).

        Returns
        -------
        list of bytes, length K
            Encoded ``foxglove.FrameTransforms``.
        """
        K, J = pos.shape[:2]
        assert J == len(self.frames)
        values = np.empty((K, J, 7), dtype="<f8")
        values[..., :3] = pos
        values[..., 3:6] = quat[..., 1:]
        values[..., 6] = quat[..., 0]
        doubles = values.view(np.uint8).reshape(K, -1)
        # The timestamp field comes first in each transform, as the sdk writes it.
        # Its varints change length with the time, so it is the sdk's encoding per
        # step, and the steps are laid out in groups of one timestamp length.
        stamps = [bytes(fm.FrameTransform(timestamp=_timestamp(int(ns))).encode())
                  for ns in stamps_ns]
        lengths = np.array([len(ts) for ts in stamps])
        out: list[bytes] = [b""] * K
        for t in np.unique(lengths):
            rows = np.flatnonzero(lengths == t)
            template, ts_at, doubles_at = self._layout(int(t))
            ts = np.frombuffer(b"".join(stamps[k] for k in rows), np.uint8).reshape(len(rows), t)
            messages = np.tile(template, (len(rows), 1))
            messages[:, ts_at] = np.tile(ts, (1, J))
            messages[:, doubles_at] = doubles[rows]
            for i, k in enumerate(rows):
                out[k] = messages[i].tobytes()
        return out

    def _layout(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step's message with a ``t``-byte timestamp field, to be filled in.

        Each transform is its field header (tag, varint length), the timestamp
        field and the frame's encoded rest. Returns that message with zeros for
        the timestamps and the placeholders for the doubles, the positions of the
        timestamp fields' bytes (J * t) and of the doubles' bytes (J * 56), in
        the order :meth:`encode` fills them.
        """
        cached = self._layouts.get(t)
        if cached is not None:
            return cached
        parts, ts_at, doubles_at, at = [], [], [], 0
        for frame, where in zip(self._frames, self._doubles, strict=True):
            head = _FIELD_TRANSFORMS + _varint(t + len(frame))
            parts += [head, bytes(t), frame]
            ts_at.append(at + len(head) + np.arange(t))
            doubles_at.append(at + len(head) + t + where)
            at += len(head) + t + len(frame)
        cached = (np.frombuffer(b"".join(parts), np.uint8), np.concatenate(ts_at),
                  np.concatenate(doubles_at))
        self._layouts[t] = cached
        return cached
