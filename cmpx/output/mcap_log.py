"""Per-step logs of every epoch in one MCAP file (``run.mcap``).

Channels, one per signal group, each message one sample of one simulation:

========================  ==============================================================
topic                     fields (``cmpx_msgs/msg/<Name>``, ROS 2 ``ros2msg`` schema, CDR)
========================  ==============================================================
``/joint_state``          hole, epoch, t, position[7] [rad], velocity[7] [rad/s]
``/torque``               hole, epoch, t, commanded[7] (tau_u, eq 11) [Nm],
                          feedforward[7] (tau_f, eq 12) [Nm]
``/task_space``           hole, epoch, t, desired[3] (p_d) [m], actual[3] (p) [m],
                          error[3] (p_d - p) [m], orientation_error[3] [rad]
``/contact``              hole, epoch, t, force (summed normal force on the tool) [N],
                          depth (tip below the hole's top) [m]
``/epoch_summary``        JSON (jsonschema): one message per hole per epoch, the row of
                          ``epochs.csv``
``/tf``                   ``foxglove.FrameTransforms`` (protobuf), one message per logged
                          step of a batch: every body's world pose in every simulation
``/scene``                ``foxglove.SceneUpdate`` (protobuf), one per execution: the
                          geoms of each simulation's bodies, in the bodies' frames
========================  ==============================================================

``/tf`` and ``/scene`` (:mod:`cmpx.output.foxglove_scene`) are written when a
scene model is given (``log.scene``); they show the robot in Foxglove's 3D
panel.

A metadata record, :data:`VERSIONS_METADATA` (``library_versions``), holds the
versions of the libraries that decide the numbers
(:func:`cmpx.provenance.library_versions`); :func:`read_metadata` reads it back.

``hole`` is the task instance's index (:class:`cmpx.learner.Setup`'s layout:
the index into ``task.holes`` when the run has one tool mass and one
duration); ``t`` the time within the execution [s]. ``log_time`` is a run
clock in ns: executions are laid end to end, so a hole's epochs follow each
other in Foxglove's timeline. Every field is
little-endian and fixed-size (int32, int32, then float64), so the CDR payload
is a 4-byte encapsulation header followed by the packed record, and numpy
builds all of an epoch's messages at once. Foxglove decodes the schemas; in
Python, :func:`read_log` gives each topic back as a numpy record array.

The file is flushed (a finished chunk, zstd) after every epoch, so a run that
is killed keeps every epoch it finished: :func:`read_log` with
``recover=True`` reads such a file, which has no summary section.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from cmpx.output.atomic import atomic_open
from cmpx.provenance import library_versions

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian
#: Name of the metadata record with the library versions.
VERSIONS_METADATA = "library_versions"


@dataclass(frozen=True)
class SignalGroup:
    """One channel of per-step signals.

    Parameters
    ----------
    topic : str
        MCAP topic, e.g. ``"/joint_state"``.
    name : str
        Message name, ``cmpx_msgs/msg/<name>``.
    fields : tuple of (str, str, int)
        Field name, numpy type code (``"i4"``, ``"f8"``) and element count.
    """

    topic: str
    name: str
    fields: tuple[tuple[str, str, int], ...]

    @property
    def dtype(self) -> np.dtype:
        """The packed little-endian record of one message (the CDR payload)."""
        return np.dtype([(n, "<" + k, (c,)) if c > 1 else (n, "<" + k) for n, k, c in self.fields])

    @property
    def schema_text(self) -> str:
        """The ``ros2msg`` schema, one field a line."""
        ros = {"i4": "int32", "f8": "float64"}
        return "\n".join(f"{ros[k]}[{c}] {n}" if c > 1 else f"{ros[k]} {n}"
                         for n, k, c in self.fields)


_HEAD = (("hole", "i4", 1), ("epoch", "i4", 1), ("t", "f8", 1))
SIGNAL_GROUPS = (
    SignalGroup("/joint_state", "JointState",
                _HEAD + (("position", "f8", 7), ("velocity", "f8", 7))),
    SignalGroup("/torque", "Torque", _HEAD + (("commanded", "f8", 7), ("feedforward", "f8", 7))),
    SignalGroup("/task_space", "TaskSpace", _HEAD + (("desired", "f8", 3), ("actual", "f8", 3),
                                                     ("error", "f8", 3),
                                                     ("orientation_error", "f8", 3))),
    SignalGroup("/contact", "Contact", _HEAD + (("force", "f8", 1), ("depth", "f8", 1))),
)
#: Which execution log (cmpx.execution.LOG_FIELDS) fills which message field.
_SOURCES = {
    "/joint_state": {"position": "q", "velocity": "q_dot"},
    "/torque": {"commanded": "tau_u", "feedforward": "tau_f"},
    "/task_space": {"desired": "p_d", "actual": "p", "error": "e", "orientation_error": "e_rot"},
    "/contact": {"force": "contact_force", "depth": "depth"},
}
SUMMARY_TOPIC = "/epoch_summary"
_SUMMARY_SCHEMA = {
    "type": "object",
    "title": "cmpx epoch summary: one row of epochs.csv",
    "properties": {
        "protocol": {"type": "string"}, "seed": {"type": "integer"},
        "hole": {"type": "integer"}, "epoch": {"type": "integer"},
        "e_p": {"type": "number"}, "e_c": {"type": "number"},
        "converged": {"type": "boolean"},
    },
}


#: The loggers by which the foxglove SDK reports a failed write, once per message.
_SDK_LOGGERS = ("foxglove", "foxglove.log_sink_set")


class _WriteFailures(logging.Filter):
    """Keeps the SDK's reports of failed writes instead of letting them print.

    A write that fails (a full disk) is logged by the SDK once per message
    and then only raised, without its cause, at the next flush; a run that
    logs thousands of messages per epoch would print thousands of warnings.
    The first report is kept here, the rest dropped.
    """

    def __init__(self):
        super().__init__()
        self.first: str | None = None

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        if "error logging message" not in text:
            return True
        if self.first is None:
            self.first = text
        return False


class McapLog:
    """Writes executions to ``run.mcap``.

    Use it as a context manager, so that the file is finished (summary and
    index written) however the run ends.

    Parameters
    ----------
    path : Path
        The file to write (truncated if it exists).
    chunk_size : int, optional
        Bytes of messages per compressed chunk before one is closed early.
    scene : mujoco.MjModel, optional
        The compiled scene (:func:`cmpx.sim.scene.compile_scene`): with it the
        file also gets ``/tf`` and ``/scene``.
    holes : numpy.ndarray, shape (H, 2), optional
        Every hole's (x, y) [m] (``task.holes``), where ``scene`` places each
        simulation's hole block; required with ``scene``.
    placement : dict of int to numpy.ndarray (H, 3), optional
        The task's bodies at every instance: body id -> ``body_pos`` rows [m]
        (:meth:`cmpx.output.rows.Instances.placement`); default the hole block
        at ``holes``.
    """

    def __init__(self, path: Path, chunk_size: int = 1 << 20, scene=None, holes=None,
                 placement=None):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.path = Path(path)
        # Its own context: the channels below reach this file and no other sink.
        self._context = foxglove.Context()
        # zstd on this thread (compression_threads=0): a run's cores belong to MuJoCo.
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=chunk_size,
                                   profile="", compression_threads=0)
        self._failures = _WriteFailures()
        self._raised = False  # a failed write already raised (close() then stays quiet)
        for name in _SDK_LOGGERS:
            logging.getLogger(name).addFilter(self._failures)
        self.closed = False
        try:
            self._writer = foxglove.open_mcap(self.path, allow_overwrite=True,
                                              context=self._context, writer_options=options)
            self._writer.write_metadata(VERSIONS_METADATA, library_versions())
        except RuntimeError as exc:  # the SDK's FoxgloveError
            self.closed = True
            self._detach()
            raise self._os_error(exc) from None
        self._channels: dict[str, Any] = {}

        def channel(topic: str, encoding: str, name: str, schema_encoding: str, data: bytes):
            self._channels[topic] = foxglove.Channel(
                topic, message_encoding=encoding, context=self._context,
                schema=foxglove.Schema(name=name, encoding=schema_encoding, data=data))

        for group in SIGNAL_GROUPS:
            channel(group.topic, "cdr", f"cmpx_msgs/msg/{group.name}", "ros2msg",
                    group.schema_text.encode())
        channel(SUMMARY_TOPIC, "json", "cmpx.EpochSummary", "jsonschema",
                json.dumps(_SUMMARY_SCHEMA).encode())
        self._scene = scene
        self._holes = None if holes is None else np.asarray(holes, dtype=float)
        self._placement = placement
        self._encoders: dict[tuple[int, ...], Any] = {}
        if scene is not None:
            if self._holes is None:
                raise ValueError("a scene needs the holes' positions")
            from cmpx.output import foxglove_scene

            for topic, (name, data) in foxglove_scene.schemas().items():
                channel(topic, "protobuf", name, "protobuf", data)
        self._clock_ns = 0

    def write_execution(self, holes: np.ndarray, epochs: np.ndarray, log: dict[str, np.ndarray],
                        summaries: list[dict[str, Any]], duration: float) -> None:
        """Write one execution of a batch: B simulations, K logged steps each.

        The file is flushed afterwards (a finished chunk), so the execution
        survives a killed run.

        Parameters
        ----------
        holes : numpy.ndarray, shape (B,), int
            Each simulation's task instance (its index into ``task.holes``
            when the run has one tool mass and one duration).
        epochs : numpy.ndarray, shape (B,), int
            Each simulation's epoch.
        log : dict of str to numpy.ndarray
            The execution's per-step records (``cmpx.execution.LOG_FIELDS``),
            each of shape (B, K, ...); ``log["t"]`` (B, K) [s].
        summaries : list of dict
            B rows for ``/epoch_summary``, one per simulation.
        duration : float
            The execution's length [s].
        """
        B, K = log["t"].shape
        stamps = self._clock_ns + np.round(log["t"][0] * 1e9).astype(np.int64)  # (K,)
        for group in SIGNAL_GROUPS:
            rec = np.zeros((K, B), dtype=group.dtype)  # time-major: messages in time order
            rec["hole"], rec["epoch"] = holes[None, :], epochs[None, :]
            rec["t"] = log["t"].T
            for field, source in _SOURCES[group.topic].items():
                rec[field] = np.swapaxes(log[source], 0, 1).reshape(rec[field].shape)
            raw = rec.reshape(-1).tobytes()
            size = group.dtype.itemsize
            send = self._channels[group.topic].log
            for i in range(K * B):
                send(_CDR_LE + raw[i * size:(i + 1) * size], log_time=int(stamps[i // B]))
        if self._scene is not None:
            self._write_scene(holes, log["q"], stamps)
        end = self._clock_ns + int(round(duration * 1e9))
        for row in summaries:
            self._channels[SUMMARY_TOPIC].log(json.dumps(row, default=_json_default).encode(),
                                              log_time=end)
        # Leave a gap after each execution so consecutive epochs never share a stamp.
        self._clock_ns = end + 1_000_000
        try:
            self._writer.flush()
        except RuntimeError as exc:  # the SDK's FoxgloveError
            self._raised = True
            raise self._os_error(exc) from None
        if self._failures.first is not None:  # a message was lost, though the flush passed
            self._raised = True
            raise self._os_error(None)

    def _os_error(self, exc: BaseException | None) -> OSError:
        """A failed write as the OSError it was, naming this file.

        The SDK raises only "attempted another write after a write method
        failed"; the cause (``StorageFull``, errno 28) is in the first report
        :class:`_WriteFailures` kept.
        """
        cause = self._failures.first or (str(exc) if exc is not None else "write failed")
        if "StorageFull" in cause or "code: 28" in cause or "No space" in cause \
                or _no_space_left(self.path.parent):
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
        return OSError(errno.EIO, cause, str(self.path))

    def _detach(self) -> None:
        for name in _SDK_LOGGERS:
            logging.getLogger(name).removeFilter(self._failures)

    def _write_scene(self, holes: np.ndarray, q: np.ndarray, stamps: np.ndarray) -> None:
        """``/scene`` at the execution's start and ``/tf`` at every logged step.

        Parameters
        ----------
        holes : numpy.ndarray, shape (B,), int
            The batch's holes.
        q : numpy.ndarray, shape (B, K, 7)
            The logged joint positions [rad].
        stamps : numpy.ndarray, shape (K,), int
            The steps' log times [ns].
        """
        from cmpx.output import foxglove_scene as fs

        model = self._scene
        key = tuple(int(h) for h in holes)
        encoder = self._encoders.get(key)
        if encoder is None:
            names = [model.body(b).name for b in range(1, model.nbody)]
            encoder = self._encoders[key] = fs.TransformEncoder(
                [fs.frame_name(h, n) for h in key for n in names])
        start = int(stamps[0]) if len(stamps) else self._clock_ns
        self._channels[fs.SCENE_TOPIC].log(fs.scene_update(model, key, start), log_time=start)
        B, K = q.shape[:2]
        pos = np.empty((K, B, model.nbody - 1, 3))
        quat = np.empty((K, B, model.nbody - 1, 4))
        for b, h in enumerate(key):
            placed = None if self._placement is None else {
                body: rows[h] for body, rows in self._placement.items()}
            p, r = fs.body_poses(model, self._holes[h], q[b], placed)
            pos[:, b], quat[:, b] = p[:, 1:], r[:, 1:]  # the world body is the root frame
        messages = encoder.encode(stamps, pos.reshape(K, -1, 3), quat.reshape(K, -1, 4))
        send = self._channels[fs.TF_TOPIC].log
        for k, data in enumerate(messages):
            send(data, log_time=int(stamps[k]))

    def close(self) -> None:
        """Finish the file (summary section and index) and close it; idempotent."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.close()
        except RuntimeError as exc:  # the SDK's FoxgloveError
            if not self._raised:
                raise self._os_error(exc) from None
            # else: a write failed before and was raised then; the file keeps
            # its finished chunks (read_log(recover=True)).
        finally:
            self._detach()

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _no_space_left(directory: Path) -> bool:
    """Whether the file system of ``directory`` has no block left for this user
    (the SDK reports some failed writes without their errno)."""
    try:
        return os.statvfs(directory).f_bavail == 0
    except OSError:
        return False


def _json_default(value: Any) -> Any:
    """numpy scalars in a summary row as Python numbers for ``json.dumps``."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def decode(topic: str, data: bytes) -> np.void:
    """One CDR message of a signal group back to a numpy record.

    Parameters
    ----------
    topic : str
        The topic of one of :data:`SIGNAL_GROUPS`.
    data : bytes
        The message's payload.

    Returns
    -------
    numpy.void
        One record of the group's :attr:`SignalGroup.dtype`.
    """
    group = next(g for g in SIGNAL_GROUPS if g.topic == topic)
    return np.frombuffer(data, dtype=group.dtype, count=1, offset=len(_CDR_LE))[0]


def read_log(path: Path, recover: bool = False, scene: bool = True) -> dict[str, Any]:
    """Every message of a ``run.mcap``, keyed by topic.

    Parameters
    ----------
    path : Path
        The file.
    recover : bool, optional
        Scan the file linearly and stop at the first damaged record, which
        reads a file whose writer was killed (no summary section) up to its
        last complete chunk.
    scene : bool, optional
        Also return ``/tf`` and ``/scene`` (and any other topic) as their raw
        payloads; False leaves them out (they are the bulk of the file).

    Returns
    -------
    dict
        Each signal group's topic -> record array, shape (n,), of its
        :attr:`SignalGroup.dtype`; ``"/epoch_summary"`` -> list of dict; any
        other topic (``/tf``, ``/scene``: protobuf,
        :mod:`cmpx.output.foxglove_scene`) -> list of bytes, in file order.
    """
    raw: dict[str, list[bytes]] = {g.topic: [] for g in SIGNAL_GROUPS}
    raw[SUMMARY_TOPIC] = []
    topics = None if scene else list(raw)
    with open(path, "rb") as f:
        if recover:
            messages = NonSeekingReader(f).iter_messages(topics=topics, log_time_order=False)
        else:
            messages = make_reader(f).iter_messages(topics=topics, log_time_order=False)
        try:
            for _, channel, message in messages:
                raw.setdefault(channel.topic, []).append(message.data)
        except (McapError, struct.error, EOFError):
            if not recover:
                raise
    out: dict[str, Any] = {}
    for group in SIGNAL_GROUPS:
        blob = b"".join(d[len(_CDR_LE):] for d in raw[group.topic])
        out[group.topic] = np.frombuffer(blob, dtype=group.dtype)
    out[SUMMARY_TOPIC] = [json.loads(d) for d in raw[SUMMARY_TOPIC]]
    out.update({topic: data for topic, data in raw.items() if topic not in out})
    return out


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The metadata records of a finished ``run.mcap``.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    dict of str to dict of str to str
        Record name (e.g. :data:`VERSIONS_METADATA`) -> its key-value pairs.
    """
    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def recover(path: Path, out: Path) -> int:
    """Rewrite a killed run's MCAP (no summary section) as a complete file.

    ``python -m cmpx.output.mcap_log RUN.mcap [OUT.mcap]`` does the same.

    Parameters
    ----------
    path : Path
        The damaged file.
    out : Path
        The complete file to write: every message up to the last complete
        chunk, with its schemas, channels and the metadata records.

    Returns
    -------
    int
        The number of messages copied.
    """
    count = 0
    with open(path, "rb") as f, atomic_open(out, "wb") as g:
        writer = Writer(g, compression=CompressionType.ZSTD)
        writer.start(profile="", library="cmpx (recovered)")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema) and record.id not in schemas:
                    schemas[record.id] = writer.register_schema(record.name, record.encoding,
                                                                record.data)
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = writer.register_channel(
                        record.topic, record.message_encoding,
                        schemas.get(record.schema_id, 0), record.metadata)
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.add_message(channels[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    count += 1
        except (McapError, struct.error, EOFError):
            pass  # the damaged tail of a killed run: everything before it is kept
        writer.finish()
    return count


if __name__ == "__main__":
    import sys

    source = Path(sys.argv[1])
    target = Path(sys.argv[2]) if len(sys.argv) > 2 else source.with_suffix(".recovered.mcap")
    print(f"{recover(source, target)} messages recovered into {target}")
