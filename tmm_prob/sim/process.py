"""Simulate an episode in a child process and stream its steps back, so that the simulation overlaps the estimation.

One episode run on its own (``tmm-prob demo``, ``tmm-prob run``) spends about half its time simulating and
ray casting, the other half estimating; in one Python process the two take turns.  The simulator depends on
nothing the estimators compute (data flows one way), so :class:`ProcessEpisodeStream` runs it in a child
process on another core and hands its steps over as they come: the same steps, bit for bit, as
:class:`~tmm_prob.sim.EpisodeStream` yields in-process for the same arguments.

Wire format (child's standard output, nothing else is written there; no pickle): a sequence of messages,
each an 8-byte little-endian length, that many bytes of UTF-8 JSON, then the raw bytes of the arrays the JSON
lists under ``"arrays"`` (``[name, dtype, shape]``, C order).  JSON carries every float as its shortest
round-trip representation, so nothing is rounded; a belief travels as arrays (NaN where a field is None).  Message kinds: ``step``, ``end`` (the relocation events and
the simulator's counters) and ``error`` (an exception in the child, raised again in the parent).

The child is ``python -m tmm_prob.sim.process`` with the episode's arguments as one JSON document on its
standard input; its standard error is the parent's.
"""

from __future__ import annotations

import json
import os
import queue
import struct
import subprocess
import sys
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..belief import BeliefState, ObjectBelief
from ..errors import FormatError, InputTypeError, TmmProbError, ValidationError
from ..observation import Frame
from ..world.geometry import CameraIntrinsics
from .agents import RobotPose
from .episode import EpisodeStep, RelocationEvent
from .household import Household, parse_household
from .person import PersonBody, PersonPose
from .render import RenderParams
from .simulator import EpisodeStream, SimParams, checked_stream_args

__all__ = ["ProcessEpisodeStream"]

_LENGTH = struct.Struct("<Q")
_DTYPES = {"<f4", "<f8", "<i4", "<i8", "|u1", "|b1"}  # what frames and poses hold; anything else is refused
_AGENTS = ("robot", "person")
_ERRORS: dict[str, type[Exception]] = {"ValidationError": ValidationError, "FormatError": FormatError,
                                       "InputTypeError": InputTypeError}


# Messages ------------------------------------------------------------------------------------
def write_message(out: BinaryIO, meta: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> None:
    """Write one message: the JSON ``meta`` (with the arrays' names, dtypes and shapes) and the arrays' bytes."""
    arrays = {k: np.ascontiguousarray(a) for k, a in (arrays or {}).items()}
    head = dict(meta, arrays=[[k, a.dtype.str, list(a.shape)] for k, a in arrays.items()])
    blob = json.dumps(head, allow_nan=True).encode()
    out.write(_LENGTH.pack(len(blob)))
    out.write(blob)
    for a in arrays.values():
        out.write(memoryview(a).cast("B"))


def _read_into(inp: BinaryIO, buf: memoryview) -> bool:
    """Fill ``buf`` from ``inp``; False at a clean end of stream before the first byte."""
    got = 0
    while got < len(buf):
        n = inp.readinto(buf[got:])
        if not n:
            if got == 0:
                return False
            raise FormatError(f"the simulator stream ended inside a message ({got} of {len(buf)} bytes)")
        got += n
    return True


def read_message(inp: BinaryIO) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """The next message of :func:`write_message`, or None at the end of the stream."""
    raw = bytearray(_LENGTH.size)
    if not _read_into(inp, memoryview(raw)):
        return None
    (n,) = _LENGTH.unpack(raw)
    blob = bytearray(n)
    if n and not _read_into(inp, memoryview(blob)):
        raise FormatError("the simulator stream ended inside a message header")
    meta = json.loads(blob)
    arrays = {}
    for name, dtype, shape in meta.pop("arrays"):
        if dtype not in _DTYPES:
            raise FormatError(f"simulator stream: array {name!r} has the dtype {dtype!r}, not one of {sorted(_DTYPES)}")
        a = np.empty(shape, dtype=np.dtype(dtype))
        if a.nbytes and not _read_into(inp, memoryview(a).cast("B")):
            raise FormatError(f"the simulator stream ended inside the array {name!r}")
        arrays[name] = a
    return meta, arrays


# Steps ---------------------------------------------------------------------------------------
def _pose_values(pose: Any) -> list[float]:
    return [getattr(pose, f.name) for f in fields(pose)]


def _frame_parts(prefix: str, fr: Frame, meta: dict, arrays: dict) -> None:
    meta[prefix] = {"t": fr.t, "agent": fr.agent}
    for name in ("T_world_cam", "depth", "rgb", "pose_cov", "instance", "person_keypoints", "T_world_cam_true"):
        value = getattr(fr, name)
        if value is not None:
            arrays[f"{prefix}.{name}"] = value


def _frame(prefix: str, meta: dict, arrays: dict, camera: CameraIntrinsics, labels: dict) -> Frame | None:
    m = meta.get(prefix)
    if m is None:
        return None
    get = lambda name: arrays.get(f"{prefix}.{name}")  # noqa: E731
    return Frame(t=m["t"], camera=camera, T_world_cam=get("T_world_cam"), depth=get("depth"), rgb=get("rgb"),
                 pose_cov=get("pose_cov"), instance=get("instance"), instance_labels=labels,
                 person_keypoints=get("person_keypoints"), agent=m["agent"], T_world_cam_true=get("T_world_cam_true"))


def _belief_parts(name: str, b: BeliefState, meta: dict, arrays: dict) -> None:
    """A belief as arrays (NaN where a field is None) and its ids, classes and statuses; a belief with mixture
    components (none of the simulator's) as its full dict."""
    objs = b.objects()
    if any(o.components for o in objs):
        meta[name] = {"dict": b.to_dict()}
        return
    meta[name] = {"t": b.t, "ids": [o.id for o in objs], "cls": [o.cls for o in objs],
                  "status": [o.status for o in objs]}
    n = len(objs)
    cov = np.full((n, 3, 3), np.nan)
    for k, o in enumerate(objs):
        if o.cov is not None:
            cov[k] = o.cov
    arrays[f"{name}.mean"] = np.array([o.mean for o in objs], dtype=float).reshape(n, 3)
    arrays[f"{name}.cov"] = cov
    arrays[f"{name}.last_seen"] = np.array([np.nan if o.last_seen is None else o.last_seen for o in objs], float)
    arrays[f"{name}.n_obs"] = np.array([o.n_obs for o in objs], dtype=np.int64)
    arrays[f"{name}.p_seen"] = np.array([np.nan if o.p_seen is None else o.p_seen for o in objs], float)


def _belief(name: str, meta: dict, arrays: dict) -> BeliefState:
    """The parent's side of :func:`_belief_parts` (the values are the child's own, valid by construction)."""
    m = meta[name]
    if "dict" in m:
        return BeliefState.from_dict(m["dict"])
    mean, cov = arrays[f"{name}.mean"], arrays[f"{name}.cov"]
    last, n_obs, p_seen = arrays[f"{name}.last_seen"], arrays[f"{name}.n_obs"], arrays[f"{name}.p_seen"]
    if not (len(m["ids"]) == len(m["cls"]) == len(m["status"]) == len(mean) == len(cov) == len(last)
            == len(n_obs) == len(p_seen)):
        raise FormatError(f"simulator stream: the fields of {name} differ in length")
    objs = []
    for k, (oid, cls, status) in enumerate(zip(m["ids"], m["cls"], m["status"])):
        objs.append(ObjectBelief._unchecked(
            oid, cls, mean[k].copy(), None if np.isnan(cov[k, 0, 0]) else cov[k].copy(), status,
            None if np.isnan(last[k]) else float(last[k]), int(n_obs[k]),
            None if np.isnan(p_seen[k]) else float(p_seen[k])))
    return BeliefState(objs, t=m["t"])


class _StepEncoder:
    """Turns the child's steps into messages; a belief is sent only when it is not the previous step's object."""

    def __init__(self, agents: tuple[str, ...]) -> None:
        self.agents = agents
        self._last: dict[str, BeliefState] = {}

    def __call__(self, s: EpisodeStep) -> tuple[dict, dict]:
        meta: dict[str, Any] = {
            "kind": "step", "t": s.t, "robot_pose": _pose_values(s.robot_pose), "person_pose": _pose_values(s.person_pose),
            "visible_to_person": sorted(s.visible_to_person), "person_visible_to_robot": bool(s.person_visible_to_robot),
            "n_keypoints_visible": int(s.n_keypoints_visible), "carried": dict(s.carried),
        }
        arrays: dict[str, np.ndarray] = {"person_keypoints": s.person_keypoints, "robot_T_world_cam": s.robot_T_world_cam,
                                         "person_T_world_cam": s.person_T_world_cam}
        if s.robot_T_world_cam_localised is not None:
            arrays["robot_T_world_cam_localised"] = s.robot_T_world_cam_localised
        for name in ("true_state", "person_belief"):
            b = getattr(s, name)
            if self._last.get(name) is b:
                meta[name] = None
            else:
                _belief_parts(name, b, meta, arrays)
            self._last[name] = b
        for agent in self.agents:
            fr = getattr(s, f"{agent}_frame")
            if fr is not None:
                _frame_parts(f"{agent}_frame", fr, meta, arrays)
        return meta, arrays


class _StepDecoder:
    """The parent's side of :class:`_StepEncoder`: messages back into :class:`~tmm_prob.sim.EpisodeStep` objects."""

    def __init__(self, camera: CameraIntrinsics, labels: dict) -> None:
        self.camera, self.labels = camera, labels
        self._last: dict[str, BeliefState] = {}

    def __call__(self, meta: dict, arrays: dict) -> EpisodeStep:
        beliefs = {}
        for name in ("true_state", "person_belief"):
            if meta[name] is None:
                if name not in self._last:
                    raise FormatError(f"simulator stream: the first step has no {name}")
            else:
                self._last[name] = _belief(name, meta, arrays)
            beliefs[name] = self._last[name]
        return EpisodeStep(
            t=meta["t"],
            robot_frame=_frame("robot_frame", meta, arrays, self.camera, self.labels),
            person_frame=_frame("person_frame", meta, arrays, self.camera, self.labels),
            true_state=beliefs["true_state"], person_belief=beliefs["person_belief"],
            person_pose=PersonPose(*meta["person_pose"]), robot_pose=RobotPose(*meta["robot_pose"]),
            person_keypoints=arrays["person_keypoints"], robot_T_world_cam=arrays["robot_T_world_cam"],
            person_T_world_cam=arrays["person_T_world_cam"], visible_to_person=set(meta["visible_to_person"]),
            person_visible_to_robot=meta["person_visible_to_robot"], n_keypoints_visible=meta["n_keypoints_visible"],
            carried=dict(meta["carried"]), robot_T_world_cam_localised=arrays.get("robot_T_world_cam_localised"),
        )


def _sim_params(d: dict) -> SimParams:
    """:class:`~tmm_prob.sim.SimParams` from its ``to_dict()`` (JSON lists back into the tuples)."""
    def tuples(x: dict) -> dict:
        return {k: tuple(v) if isinstance(v, list) else v for k, v in x.items()}

    d = dict(d)
    render = RenderParams(**tuples(d.pop("render")))
    body = PersonBody(**tuples(d.pop("body")))
    return SimParams(**tuples(d), render=render, body=body)


# The parent's side -----------------------------------------------------------------------------
class ProcessEpisodeStream:
    """:class:`~tmm_prob.sim.EpisodeStream` with the simulation in a child process (see the module docstring).

    Arguments as :func:`~tmm_prob.sim.iter_episode`, plus:

    Parameters
    ----------
    agents : tuple of str
        Whose frames to hand over (``"robot"``, ``"person"``); the other agent's frames are None, as with
        :func:`~tmm_prob.sim.load_episode`.  The estimators read only the robot's: half the data to copy.
    buffer_steps : int
        How many steps the simulator may run ahead of the consumer.

    The header (``config``, ``household``, ``grid``, the initial beliefs, ``tidy_state``, ``instance_labels``,
    ``n_steps``) is there at once, computed here exactly as in the child; ``events`` and ``stats`` are the child's,
    filled in when the last step has been read.  The child starts at construction, so that its start-up and its
    first steps overlap whatever the caller sets up before iterating; iterate once.  Leaving the loop early, or
    :meth:`close`, ends the child.

    Raises
    ------
    ValidationError, FormatError, InputTypeError
        Bad arguments, as :class:`~tmm_prob.sim.EpisodeStream` (checked here, before any process starts).
    RuntimeError
        The child failed (its traceback is on standard error) or ended before the last step.
    """

    def __init__(self, scenario: str, seed: int, household: str | Household = "default",
                 duration_s: float | None = None, rate_hz: float = 10.0, camera: CameraIntrinsics | None = None,
                 render: bool = True, params: SimParams | None = None, agents: tuple[str, ...] = _AGENTS,
                 buffer_steps: int = 32) -> None:
        agents = tuple(agents)
        if not agents or not set(agents) <= set(_AGENTS):
            raise ValidationError(f"agents must be a non-empty subset of {_AGENTS}, got {agents!r}")
        if isinstance(buffer_steps, bool) or not isinstance(buffer_steps, int) or buffer_steps < 1:
            raise ValidationError(f"buffer_steps must be a positive integer, got {buffer_steps!r}")
        # the arguments are checked as EpisodeStream checks them, then the child starts (its start-up is the
        # longer), then the header is computed here
        camera, duration, params, hh = checked_stream_args(scenario, seed, household, duration_s, rate_hz, camera,
                                                           params)
        spec = {"scenario": scenario, "seed": int(seed), "household": hh.data, "household_source": hh.source,
                "duration_s": duration, "rate_hz": float(rate_hz), "camera": camera.to_dict(), "render": bool(render),
                "params": params.to_dict(), "agents": list(agents)}
        self._started = False
        self._queue: queue.Queue = queue.Queue(maxsize=buffer_steps)
        self._stop = threading.Event()
        self._proc = _spawn(spec)
        self._reader = threading.Thread(target=self._read, name="tmm_prob-simulator-reader", daemon=True)
        self._reader.start()
        try:
            local = EpisodeStream(scenario, seed, hh, duration, rate_hz, camera, render, params)
        except BaseException:
            self.close()
            raise
        for name in ("config", "household", "grid", "initial_robot_belief", "initial_person_belief", "tidy_state",
                     "instance_labels", "n_steps", "camera", "params", "scenario", "render", "rate_hz", "duration_s"):
            setattr(self, name, getattr(local, name))
        self.events: list[RelocationEvent] = []
        self.stats: Counter = Counter()
        self.agents = agents

    def _put(self, item: Any) -> None:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return
            except queue.Full:  # look at the stop flag again
                continue

    def _read(self) -> None:
        """The reader thread: messages off the pipe into the queue (only I/O; the GIL is free while it waits)."""
        try:
            while not self._stop.is_set():
                msg = read_message(self._proc.stdout)
                self._put(msg)
                if msg is None or msg[0].get("kind") in ("end", "error"):
                    return
        except BaseException as exc:
            self._put(exc)

    def close(self) -> None:
        """End the child process and the reader (iterating to the end, or leaving the loop, does it too)."""
        self._stop.set()
        proc = self._proc
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        if self._reader.is_alive():
            self._reader.join()
        if proc.stdout is not None:
            proc.stdout.close()

    def __del__(self) -> None:  # a stream never iterated must not leave its child running
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()

    def __iter__(self) -> Iterator[EpisodeStep]:
        if self._started:
            raise RuntimeError("an EpisodeStream can be iterated only once")
        self._started = True
        return self._run()

    def _run(self) -> Iterator[EpisodeStep]:
        decode = _StepDecoder(self.camera, self.instance_labels)
        try:
            while True:
                msg = self._queue.get()
                if isinstance(msg, BaseException):
                    raise msg
                if msg is None:
                    rc = self._proc.wait()
                    raise RuntimeError(f"the simulator process ended (exit code {rc}) before the last step; "
                                       "its error is above, on standard error")
                meta, arrays = msg
                kind = meta.get("kind")
                if kind == "step":
                    yield decode(meta, arrays)
                elif kind == "end":
                    self.events.extend(RelocationEvent.from_dict(e) for e in meta["events"])
                    self.stats.update(meta["stats"])
                    return
                elif kind == "error":
                    cls = _ERRORS.get(meta["type"])
                    if cls is not None:
                        raise cls(meta["message"])
                    raise RuntimeError(f"the simulator process failed: {meta['type']}: {meta['message']}")
                else:
                    raise FormatError(f"simulator stream: unknown message kind {kind!r}")
        finally:
            self.close()


def _spawn(spec: dict) -> subprocess.Popen:
    """``python -m tmm_prob.sim.process`` with ``spec`` on its standard input (this very ``tmm_prob`` first on its path)."""
    import tmm_prob

    env = dict(os.environ)
    package_root = str(Path(tmm_prob.__file__).resolve().parents[1])
    env["PYTHONPATH"] = package_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([sys.executable, "-m", "tmm_prob.sim.process"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, env=env)
    try:
        proc.stdin.write(json.dumps(spec).encode())
        proc.stdin.close()
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc


# The child's side ------------------------------------------------------------------------------
def _child(spec: dict, out: BinaryIO) -> None:
    household = parse_household(spec["household"], source=spec["household_source"])
    stream = EpisodeStream(spec["scenario"], spec["seed"], household, spec["duration_s"], spec["rate_hz"],
                           CameraIntrinsics.from_dict(spec["camera"]), spec["render"], _sim_params(spec["params"]))
    stream._person_rgb = "person" in spec["agents"]  # nobody looks at the person's colour image
    encode = _StepEncoder(tuple(spec["agents"]))
    for step in stream:
        write_message(out, *encode(step))
    write_message(out, {"kind": "end", "events": [e.to_dict() for e in stream.events], "stats": dict(stream.stats)})


def main() -> int:
    """The child process: read the episode's arguments (JSON) on stdin, stream its steps on stdout."""
    out = os.fdopen(os.dup(1), "wb", buffering=1 << 20)
    os.dup2(2, 1)  # whatever else prints goes to standard error, never into the stream
    sys.stdout = sys.stderr
    try:
        spec = json.loads(sys.stdin.buffer.read())
        try:
            _child(spec, out)
        except TmmProbError as exc:
            write_message(out, {"kind": "error", "type": type(exc).__name__, "message": str(exc)})
        except Exception as exc:
            import traceback

            traceback.print_exc()
            write_message(out, {"kind": "error", "type": type(exc).__name__, "message": str(exc)})
        out.flush()
    except (BrokenPipeError, KeyboardInterrupt) as exc:  # the parent stopped reading, or Ctrl-C: say nothing
        os.dup2(os.open(os.devnull, os.O_WRONLY), out.fileno())  # the flush at exit goes nowhere
        return 130 if isinstance(exc, KeyboardInterrupt) else 1
    return 0


if __name__ == "__main__":  # pragma: no cover - runs as the child process
    sys.exit(main())
