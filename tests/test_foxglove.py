"""run.mcap's 3D view (cmpx/output/foxglove_scene.py): /tf and /scene decoded with
the protobuf classes of foxglove-schemas-protobuf, and with the schemas the file
itself carries, as Foxglove reads them."""

import mujoco
import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader

from cmpx.config import default_conf
from cmpx.output import foxglove_scene as fs
from cmpx.output.mcap_log import McapLog, read_log
from cmpx.sim.scene import HOLE_BODY, TOOL_BODY, TOOL_LENGTH, compile_scene, table_z

HOLES = (0, 6)
#: A short run: two holes in one batch, two epochs each (e_c never met), a 0.6 s movement.
RUN = ("experiment=quick", "task.only=[0,6]", "learner.max_epochs=2", "learner.e_c=0.001",
       "task.t_approach=0.3", "task.t_insert=0.2", "task.t_hold=0.1")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The learn command's run in this process (the console script's is tested elsewhere)."""
    from cmpx.commands import COMMANDS

    out = tmp_path_factory.mktemp("foxglove_run")
    COMMANDS["learn"].run(default_conf(RUN), out)
    return out


def _messages(path, topic):
    with open(path, "rb") as f:
        return [(m.log_time, m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


@pytest.fixture(scope="module")
def model():
    conf = default_conf()
    return compile_scene(conf.robot, conf.task, start_keyframe=False)


def test_every_tf_message_has_a_frame_for_every_body_of_every_hole(run, model):
    log = read_log(run / "run.mcap")
    steps = len(np.unique(log["/joint_state"]["t"]))
    tf = _messages(run / "run.mcap", fs.TF_TOPIC)
    assert len(tf) == 2 * steps  # one per logged step per execution: 2 epochs, one batch
    bodies = [model.body(b).name for b in range(1, model.nbody)]
    expected = {fs.frame_name(h, b) for h in HOLES for b in bodies}
    for stamp, data in tf:
        msg = FrameTransforms.FromString(data)
        assert {t.child_frame_id for t in msg.transforms} == expected
        for t in msg.transforms:
            assert t.parent_frame_id == fs.WORLD_FRAME
            assert t.timestamp.ToNanoseconds() == stamp
            q = [t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z]
            assert abs(np.linalg.norm(q) - 1.0) < 1e-9


def test_tf_puts_the_peg_tip_where_the_simulation_logged_it(run):
    """The tool frame's pose (our kinematics of the logged q) times the tool's length
    is the tip the 1 kHz loop logged (/task_space actual), step by step."""
    log = read_log(run / "run.mcap")
    ts = log["/task_space"]
    tf = _messages(run / "run.mcap", fs.TF_TOPIC)
    for k in (0, len(tf) // 3, len(tf) - 1):
        msg = FrameTransforms.FromString(tf[k][1])
        frames = {t.child_frame_id: t for t in msg.transforms}
        for h in HOLES:
            t = frames[fs.frame_name(h, TOOL_BODY)]
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, np.array([t.rotation.w, t.rotation.x, t.rotation.y,
                                             t.rotation.z]))
            tip = np.array([t.translation.x, t.translation.y, t.translation.z]) + \
                R.reshape(3, 3) @ np.array([0.0, 0.0, TOOL_LENGTH])
            logged = ts["actual"][(ts["hole"] == h)][k]
            np.testing.assert_allclose(tip, logged, atol=1e-9)
            # each simulation's hole block sits at its own hole, on the table
            block = frames[fs.frame_name(h, HOLE_BODY)].translation
            conf = default_conf(RUN)
            np.testing.assert_allclose([block.x, block.y, block.z],
                                       [*conf.task.holes[h], table_z(conf.task)], atol=1e-12)


def test_scene_once_per_execution_each_entity_on_a_tf_frame(run, model):
    scene = _messages(run / "run.mcap", fs.SCENE_TOPIC)
    tf = _messages(run / "run.mcap", fs.TF_TOPIC)
    assert len(scene) == 2  # two epochs of one batch
    frames = {t.child_frame_id for t in FrameTransforms.FromString(tf[0][1]).transforms}
    with_geoms = {model.body(b).name for b in set(model.geom_bodyid) - {0}}
    for stamp, data in scene:
        msg = SceneUpdate.FromString(data)
        assert [d.type for d in msg.deletions] == [1]  # ALL: holes that left the batch vanish
        ids = {e.id for e in msg.entities}
        assert ids == {fs.WORLD_FRAME} | {fs.frame_name(h, b) for h in HOLES for b in with_geoms}
        for e in msg.entities:
            assert e.frame_id == fs.WORLD_FRAME or e.frame_id in frames
            assert e.frame_locked and e.timestamp.ToNanoseconds() == stamp
            assert len(e.cubes) + len(e.cylinders) + len(e.spheres) + len(e.triangles) > 0
        assert stamp in {s for s, _ in tf}  # the execution's first step
        world = next(e for e in msg.entities if e.id == fs.WORLD_FRAME)
        assert len(world.cubes) == 1  # the table (the floor plane is left to the panel's grid)
        peg_holder = next(e for e in msg.entities if e.id == fs.frame_name(6, TOOL_BODY))
        assert len(peg_holder.cubes) == 2


def test_the_files_own_schemas_decode_every_message(run):
    """What Foxglove does: build the classes from the schema records in the file."""
    from mcap_protobuf.decoder import DecoderFactory

    counts = {fs.TF_TOPIC: 0, fs.SCENE_TOPIC: 0}
    with open(run / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, decoded in reader.iter_decoded_messages(topics=list(counts)):
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            assert schema.name == {fs.TF_TOPIC: "foxglove.FrameTransforms",
                                   fs.SCENE_TOPIC: "foxglove.SceneUpdate"}[channel.topic]
            counts[channel.topic] += 1
            assert len(decoded.transforms if channel.topic == fs.TF_TOPIC else decoded.entities)
    assert counts[fs.TF_TOPIC] > 0 and counts[fs.SCENE_TOPIC] == 2


def test_log_scene_false_leaves_tf_and_scene_out(tmp_path):
    log = {"t": np.zeros((1, 3)), "q": np.zeros((1, 3, 7)), "q_dot": np.zeros((1, 3, 7)),
           "tau_u": np.zeros((1, 3, 7)), "tau_f": np.zeros((1, 3, 7)), "p": np.zeros((1, 3, 3)),
           "p_d": np.zeros((1, 3, 3)), "e": np.zeros((1, 3, 3)), "e_rot": np.zeros((1, 3, 3)),
           "contact_force": np.zeros((1, 3)), "depth": np.zeros((1, 3))}
    log["t"][0] = [0.0, 0.01, 0.02]
    conf = default_conf()
    for scene, path in ((None, tmp_path / "off.mcap"),
                        (compile_scene(conf.robot, conf.task, start_keyframe=False),
                         tmp_path / "on.mcap")):
        with McapLog(path, scene=scene, holes=[[0.5, 0.0]]) as mcap:
            mcap.write_execution(np.array([0]), np.array([1]), log, [{"hole": 0}], 0.03)
        with open(path, "rb") as f:
            topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
        assert (fs.TF_TOPIC in topics) == (scene is not None)
        assert (fs.SCENE_TOPIC in topics) == (scene is not None)
        assert "/joint_state" in topics


def test_encoder_matches_the_sdk_message_by_message():
    """The numpy-patched encoding decodes to what the sdk encodes object by object,
    zeros (written explicitly) and large stamps (longer varints) included."""
    import foxglove.messages as fm

    rng = np.random.default_rng(3)
    frames = ["world_child", "hole12/lwr_link7", "x" * 200]  # a name past one varint byte
    K = 4
    pos = rng.normal(size=(K, 3, 3))
    quat = rng.normal(size=(K, 3, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    pos[1, 0] = 0.0
    quat[2, 1] = [1.0, 0.0, 0.0, 0.0]
    stamps = np.array([0, 999_999_999, 1_000_000_000, 123_456_789_012_345])
    encoded = fs.TransformEncoder(frames).encode(stamps, pos, quat)
    for k in range(K):
        ts = fm.Timestamp(sec=int(stamps[k]) // 10**9, nsec=int(stamps[k]) % 10**9)
        reference = fm.FrameTransforms(transforms=[fm.FrameTransform(
            timestamp=ts, parent_frame_id="world", child_frame_id=name,
            translation=fm.Vector3(x=p[0], y=p[1], z=p[2]),
            rotation=fm.Quaternion(x=q[1], y=q[2], z=q[3], w=q[0]))
            for name, p, q in zip(frames, pos[k].tolist(), quat[k].tolist(), strict=True)])
        assert FrameTransforms.FromString(encoded[k]) == \
            FrameTransforms.FromString(bytes(reference.encode()))


def _decoded(model, geom):
    """A geom's primitives, read back through an encoded SceneEntity."""
    import foxglove.messages as fm
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity

    entity = fm.SceneEntity(id="e", frame_id="f", **fs.geom_primitives(model, geom))
    return SceneEntity.FromString(bytes(entity.encode()))


def test_geoms_become_primitives_of_their_size():
    """An analytic model: a box, a capsule and a tetrahedron mesh."""
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
      <worldbody><body name="b" pos="0 0 1">
        <geom name="box" type="box" size="0.1 0.2 0.3" pos="0.5 0 0"/>
        <geom name="cap" type="capsule" size="0.05 0.4" euler="90 0 0"/>
        <geom name="tet" type="mesh" mesh="tet"/>
      </body></worldbody></mujoco>""")
    box = _decoded(m, m.geom("box").id).cubes[0]
    assert (box.size.x, box.size.y, box.size.z) == pytest.approx((0.2, 0.4, 0.6))
    assert box.pose.position.x == pytest.approx(0.5)
    cap = _decoded(m, m.geom("cap").id)
    cyl = cap.cylinders[0]
    assert (cyl.size.x, cyl.size.z) == pytest.approx((0.1, 0.8))
    # rotated 90 deg about x: the capsule's axis is the body's -y; its caps at y = -+0.4
    ends = sorted(s.pose.position.y for s in cap.spheres)
    assert ends == pytest.approx([-0.4, 0.4], abs=1e-12)
    assert len(cap.spheres) == 2 and all(s.size.x == pytest.approx(0.1) for s in cap.spheres)
    tri = _decoded(m, m.geom("tet").id).triangles[0]
    assert len(tri.points) == 4 and len(tri.indices) == 12 and max(tri.indices) == 3
    # The mesh's vertices in the geom frame, placed by the geom's pose, are the input's.
    R = np.empty(9)
    g = m.geom("tet").id
    mujoco.mju_quat2Mat(R, m.geom_quat[g])
    assert (tri.pose.position.x, tri.pose.position.y) == pytest.approx(m.geom_pos[g][:2])
    world = np.array([[p.x, p.y, p.z] for p in tri.points]) @ R.reshape(3, 3).T + m.geom_pos[g]
    # (MuJoCo keeps mesh vertices in float32)
    assert sorted(map(tuple, np.round(world, 6) + 0.0)) == [(0, 0, 0), (0, 0, 1), (0, 1, 0),
                                                            (1, 0, 0)]


def test_the_layout_is_the_librarys_and_names_what_the_run_has(run):
    """docs/foxglove-layout.json is cmpx.output.foxglove_layout's (what
    experiments/foxglove_layout.py writes), and every message path in it names a
    topic of run.mcap and a field of its schema."""
    import json
    import re

    from conftest import ROOT

    from cmpx.output.foxglove_layout import layout_json
    from cmpx.output.mcap_log import SIGNAL_GROUPS

    committed = ROOT / "docs" / "foxglove-layout.json"
    assert layout_json() == committed.read_text()
    text = committed.read_text()
    layout = json.loads(text)
    assert layout["variables"] == {"hole": 6}
    paths = re.findall(r'"(?:value|xValuePath|topicPath)": "([^"]+)"', text)
    with open(run / "run.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    fields = {g.topic: {n for n, _, _ in g.fields} for g in SIGNAL_GROUPS}
    fields["/epoch_summary"] = {"hole", "epoch", "e_p"}
    for path in paths:
        m = re.fullmatch(r"(/\w+)(\{hole==\$hole\})?(?:\.(\w+)(\[\d\])?)?", path)
        assert m, path
        assert m[1] in topics, path
        assert m[3] is None or m[3] in fields[m[1]], path
    assert {fs.TF_TOPIC, fs.SCENE_TOPIC} <= topics
    panels = re.findall(r'"panelType": "(\w+)"', text)
    assert {"ThreeDee", "Plot", "VariableSlider", "Table"} <= set(panels)
