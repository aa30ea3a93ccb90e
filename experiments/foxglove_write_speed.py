"""Write speed of the two Foxglove schema libraries on the same ``/tf`` messages.

Both libraries encode the same ``foxglove.FrameTransforms`` messages (one per
logged step per simulation, one transform per body of the scene, poses from
``mujoco.mj_kinematics`` of the arm moving through its range) and hand them to
the same ``mcap`` writer as ``run.mcap`` uses (zstd chunks, in memory):

``foxglove-sdk``
    ``foxglove.messages.FrameTransforms(...).encode()`` (Rust, through PyO3).
``foxglove-schemas-protobuf``
    ``foxglove_schemas_protobuf.FrameTransforms_pb2.FrameTransforms`` filled and
    ``SerializeToString()`` (Google's protobuf runtime, upb backend).

The payloads of the two are checked to decode to the same message. Prints one
line per library: messages per second and microseconds per message (the best
of ``--repeats``, the libraries alternated), the encode share and the file size.

Usage::

    python experiments/foxglove_write_speed.py [--sims 13] [--steps 401] [--repeats 3]
"""

from __future__ import annotations

import argparse
import io
import sys
import time

import mujoco
import numpy as np
from mcap.writer import CompressionType, Writer

from cmpx.config import default_conf
from cmpx.sim.scene import arm_indices, compile_scene


def poses(n_msgs: int, seed: int = 0) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Body names and world poses (n_msgs, nbody-1, 3) [m], (n_msgs, nbody-1, 4) (w, x, y, z)."""
    conf = default_conf()
    model = compile_scene(conf.robot, conf.task)
    data = mujoco.MjData(model)
    qadr, _ = arm_indices(model)
    rng = np.random.default_rng(seed)
    pos = np.empty((n_msgs, model.nbody - 1, 3))
    quat = np.empty((n_msgs, model.nbody - 1, 4))
    for i in range(n_msgs):
        data.qpos[qadr] = rng.uniform(-1.0, 1.0, 7)
        mujoco.mj_kinematics(model, data)
        pos[i], quat[i] = data.xpos[1:], data.xquat[1:]
    return [model.body(b).name for b in range(1, model.nbody)], pos, quat


def encode_sdk(names, stamp, pos, quat) -> bytes:
    import foxglove.messages as fm

    ts = fm.Timestamp(sec=stamp // 1_000_000_000, nsec=stamp % 1_000_000_000)
    return bytes(fm.FrameTransforms(transforms=[
        fm.FrameTransform(timestamp=ts, parent_frame_id="world", child_frame_id=name,
                          translation=fm.Vector3(x=p[0], y=p[1], z=p[2]),
                          rotation=fm.Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]))
        for name, p, q in zip(names, pos.tolist(), quat.tolist(), strict=True)]).encode())


def encode_pb(names, stamp, pos, quat) -> bytes:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    msg = FrameTransforms()
    for name, p, q in zip(names, pos.tolist(), quat.tolist(), strict=True):
        t = msg.transforms.add()
        t.timestamp.FromNanoseconds(stamp)
        t.parent_frame_id, t.child_frame_id = "world", name
        t.translation.x, t.translation.y, t.translation.z = p
        t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z = q
    return msg.SerializeToString()


def schema_sdk() -> tuple[str, bytes]:
    import foxglove.messages as fm

    s = fm.FrameTransforms.get_schema()
    return s.name, bytes(s.data)


def schema_pb() -> tuple[str, bytes]:
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap_protobuf.schema import build_file_descriptor_set

    data = build_file_descriptor_set(FrameTransforms).SerializeToString()
    return "foxglove.FrameTransforms", data


def write(encode, schema, names, pos, quat) -> tuple[float, float, int]:
    """Seconds in total and in encoding, and bytes, to write every message once."""
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=1 << 20, compression=CompressionType.ZSTD)
    w.start(profile="", library="bench")
    name, data = schema()
    channel = w.register_channel("/tf", "protobuf",
                                 w.register_schema(name, "protobuf", data))
    encoding = 0.0
    start = time.perf_counter()
    for i in range(len(pos)):
        stamp = 10_000_000 * i
        t0 = time.perf_counter()
        payload = encode(names, stamp, pos[i], quat[i])
        encoding += time.perf_counter() - t0
        w.add_message(channel, stamp, payload, stamp, i)
    w.finish()
    return time.perf_counter() - start, encoding, len(buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sims", type=int, default=13, help="simulations per execution")
    ap.add_argument("--steps", type=int, default=401, help="logged steps per execution")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    names, pos, quat = poses(args.sims * args.steps)
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    a, b = (FrameTransforms.FromString(f(names, 123, pos[0], quat[0]))
            for f in (encode_sdk, encode_pb))
    assert a == b, "the two libraries encode different messages"
    n = len(pos)
    print(f"{n} FrameTransforms messages of {len(names)} transforms each "
          f"({args.sims} simulations x {args.steps} steps), best of {args.repeats}:")
    cases = (("foxglove-sdk", encode_sdk, schema_sdk),
             ("foxglove-schemas-protobuf", encode_pb, schema_pb))
    # Alternated, the fastest of each counts: other jobs on the machine slow both alike.
    results: dict[str, list] = {label: [] for label, _, _ in cases}
    for _ in range(args.repeats):
        for label, enc, sch in cases:
            results[label].append(write(enc, sch, names, pos, quat))
    for label, _, _ in cases:
        total, encoding, size = min(results[label], key=lambda r: r[0])
        print(f"  {label:<26} {n / total:9.0f} msg/s  {1e6 * total / n:6.1f} us/msg "
              f"(encoding {1e6 * encoding / n:5.1f})  {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
