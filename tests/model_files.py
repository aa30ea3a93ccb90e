"""Small robot model files the tests write (nothing is downloaded): an MJCF chain
of hinges, binary STL boxes, and a URDF of the LWR-4 with package:// meshes, fixed
links and a mimic-coupled gripper."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np


def chain_mjcf(path: Path, hinges: int = 7, masses=None, mesh: str | None = None) -> Path:
    """An arm of ``hinges`` links stacked 0.2 m apart (axes z, y, z, ...), motors at
    100 Nm; ``masses`` [kg] per link (default 2); ``mesh``: link 1's collision mesh file."""
    masses = [2.0] * hinges if masses is None else masses
    asset = f'<asset><mesh name="m" file="{mesh}"/></asset>' if mesh else ""
    body, close = "", ""
    for k in range(hinges):
        axis = "0 0 1" if k % 2 == 0 else "0 1 0"
        geom = '<geom type="mesh" mesh="m"/>' if mesh and k == 0 else \
            '<geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.05"/>'
        body += (f'<body name="link{k + 1}" pos="0 0 {0.1 if k == 0 else 0.2}">'
                 f'<inertial pos="0 0 0.1" mass="{masses[k]}" diaginertia="0.01 0.01 0.005"/>'
                 f'<joint name="joint{k + 1}" axis="{axis}" range="-2.5 2.5"/>{geom}')
        close += "</body>"
    motors = "".join(f'<motor joint="joint{k + 1}" ctrlrange="-100 100"/>' for k in range(hinges))
    path.write_text(f'<mujoco model="chain"><compiler angle="radian"/>{asset}<worldbody>'
                    f'<body name="base">{body}{close}</body></worldbody>'
                    f'<actuator>{motors}</actuator></mujoco>')
    return path


def box_stl(path: Path, half=(0.5, 0.5, 0.5)) -> Path:
    """A binary STL of a box centred on the origin, half sizes ``half``."""
    hx, hy, hz = half
    corners = np.array([[x, y, z] for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = []
    for a, b, c, d in quads:
        triangles += [(a, b, c), (a, c, d)]
    data = bytearray(b"\0" * 80 + struct.pack("<I", len(triangles)))
    for tri in triangles:
        p = corners[list(tri)]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        data += struct.pack("<12fH", *n, *p.ravel(), 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(data))
    return path


def _inertia_xml(model, b: int) -> str:
    """A compiled body's inertial as URDF (the full tensor about its centre of mass)."""
    rot = np.zeros(9)
    import mujoco

    mujoco.mju_quat2Mat(rot, model.body_iquat[b])
    rot = rot.reshape(3, 3)
    tensor = rot @ np.diag(model.body_inertia[b]) @ rot.T
    c = [float(v) for v in model.body_ipos[b]]
    tensor = tensor.tolist()
    return (f'<inertial><origin xyz="{c[0]!r} {c[1]!r} {c[2]!r}"/>'
            f'<mass value="{float(model.body_mass[b])!r}"/>'
            f'<inertia ixx="{tensor[0][0]!r}" iyy="{tensor[1][1]!r}" izz="{tensor[2][2]!r}" '
            f'ixy="{tensor[0][1]!r}" ixz="{tensor[0][2]!r}" iyz="{tensor[1][2]!r}"/></inertial>')


def lwr_urdf(folder: Path) -> Path:
    """The built-in LWR-4's links as a URDF in a ROS-style package ``test_arm``:
    ``urdf/arm.urdf`` with ``package://test_arm/meshes/*.stl`` collision boxes and
    ``.dae`` visuals (never written: a URDF's visuals are not loaded), a fixed
    ``tool_flange`` link on link 7, a fixed 0.2 kg ``hand`` on it and two fingers on
    prismatic joints, the second a ``<mimic>`` of the first."""
    from cmpx.config import default_conf
    from cmpx.sim.fingerprint import arm_model

    model = arm_model(default_conf(["robot=lwr4"]).robot)
    package = folder / "test_arm"
    box_stl(package / "meshes" / "link.stl", (0.05, 0.05, 0.08))
    box_stl(package / "meshes" / "finger.stl", (0.01, 0.01, 0.02))
    names = [model.body(b).name for b in range(1, model.nbody)]
    parts = ['<robot name="test_arm">']
    for b, name in enumerate(names, start=1):
        mesh = ('<collision><origin xyz="0 0 0.1"/><geometry><mesh '
                'filename="package://test_arm/meshes/link.stl"/></geometry></collision>'
                if b < model.nbody - 1 else "")
        visual = ('<visual><geometry><mesh filename="package://test_arm/meshes/link.dae"/>'
                  '</geometry></visual>')
        parts.append(f'<link name="{name}">{_inertia_xml(model, b)}{visual}{mesh}</link>')
    for j in range(model.njnt):
        b = model.jnt_bodyid[j]
        x, y, z = model.body_pos[b].tolist()
        ax = model.jnt_axis[j].tolist()
        lo, hi = model.jnt_range[j].tolist()
        effort = float(model.actuator_ctrlrange[j, 1])
        parts.append(
            f'<joint name="{model.joint(j).name}" type="revolute">'
            f'<parent link="{names[model.body_parentid[b] - 1]}"/><child link="{names[b - 1]}"/>'
            f'<origin xyz="{x!r} {y!r} {z!r}"/><axis xyz="{ax[0]} {ax[1]} {ax[2]}"/>'
            f'<limit lower="{lo!r}" upper="{hi!r}" effort="{effort!r}" velocity="2"/></joint>')
    last = names[-1]
    finger = ('<collision><geometry><mesh filename="package://test_arm/meshes/finger.stl"/>'
              '</geometry></collision>')
    small = ('<inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" '
             'ixz="0" iyz="0"/></inertial>')
    parts += [
        '<link name="tool_flange"/>',
        f'<joint name="flange_fixed" type="fixed"><parent link="{last}"/>'
        '<child link="tool_flange"/><origin xyz="0 0 0"/></joint>',
        '<link name="hand"><inertial><mass value="0.2"/><inertia ixx="1e-4" iyy="1e-4" '
        'izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial></link>',
        '<joint name="hand_fixed" type="fixed"><parent link="tool_flange"/>'
        '<child link="hand"/><origin xyz="0 0 -0.02"/></joint>',
    ]
    for side, sign in (("left", 1), ("right", -1)):
        mimic = '<mimic joint="finger_left_joint"/>' if side == "right" else ""
        parts += [
            f'<link name="finger_{side}">{small}{finger}</link>',
            f'<joint name="finger_{side}_joint" type="prismatic"><parent link="hand"/>'
            f'<child link="finger_{side}"/><origin xyz="0 {0.06 * sign} 0"/>'
            f'<axis xyz="0 {sign} 0"/><limit lower="0" upper="0.02" effort="20" velocity="0.1"/>'
            f'{mimic}</joint>',
        ]
    parts.append("</robot>")
    path = package / "urdf" / "arm.urdf"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(parts))
    return path
