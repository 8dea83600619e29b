"""THE Foxglove channels of cpmctl, and the messages on them, for the live bridge and for MCAP.

One :class:`Publisher` logs into a ``foxglove.Context``; whatever sinks that context has (the
WebSocket server of ``cpmctl foxglove``, an MCAP file of the telemetry writer or of ``cpmctl
experiment --mcap``) get the same channels with the same schemas:

=====================  ===========================  =================================================
topic                  schema (encoding)            content
=====================  ===========================  =================================================
/tf                    foxglove.FrameTransforms     base -> waist -> upper arm -> forearm -> tool, from q
                       (protobuf)                   (:mod:`cpmctl.foxglove.frames`)
/cpm/scene             foxglove.SceneUpdate         the links as a line strip and joint spheres, the
                       (protobuf)                   desired path circle (17), the wrist's trace
/cpm/joints            foxglove.JointStates         q [rad], q' [rad/s] of waist, shoulder, elbow, wrist
/cpm/voltages          cpmctl.Voltages (json)       u1..u4 [V] sent (13)
/cpm/transversal       cpmctl.Transversal (json)    xi (20) [SI], eta (20) [m, m/s], errors in mm / deg
/cpm/path_plane        cpmctl.PathPlane (json)      the wrist in the path's frame [mm] (Figs. 3, 4 view)
/cpm/log               foxglove.Log (protobuf)      mode changes and faults, by name
=====================  ===========================  =================================================

No I/O of its own: the sinks belong to the caller.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence

import foxglove
from foxglove import Channel
from foxglove.channels import FrameTransformsChannel, JointStatesChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from cpmctl.foxglove import frames as F

JOINT_NAMES = ("waist", "shoulder", "elbow", "wrist")
TOPIC_TF = "/tf"
TOPIC_SCENE = "/cpm/scene"
TOPIC_JOINTS = "/cpm/joints"
TOPIC_VOLTAGES = "/cpm/voltages"
TOPIC_TRANSVERSAL = "/cpm/transversal"
TOPIC_PATH_PLANE = "/cpm/path_plane"
TOPIC_LOG = "/cpm/log"

_NUM = {"type": "number"}


def _vec(n: int, doc: str) -> dict:
    return {"type": "array", "items": _NUM, "minItems": n, "maxItems": n, "description": doc}


JSON_SCHEMAS: dict[str, tuple[str, dict]] = {
    TOPIC_VOLTAGES: ("cpmctl.Voltages", {
        "type": "object",
        "properties": {"u": _vec(4, "motor voltages u1..u4 sent, after saturation [V] (13)")},
        "required": ["u"],
    }),
    TOPIC_TRANSVERSAL: ("cpmctl.Transversal", {
        "type": "object",
        "properties": {
            "xi": _vec(6, "transversal state xi (20): lam1 [m], lam1' [m/s], lam2 [m], lam2' [m/s], "
                          "lam3 [rad], lam3' [rad/s]"),
            "eta": _vec(2, "tangential state eta (20): arc position [m], path speed [m/s]"),
            "cylinder_error_mm": {**_NUM, "description": "xi_1^1: radial error from the cylinder [mm]"},
            "plane_error_mm": {**_NUM, "description": "xi_2^1: error out of the path's plane [mm]"},
            "pitch_error_deg": {**_NUM, "description": "xi_3^1: end-effector pitch error [deg]"},
            "distance_mm": {**_NUM, "description": "distance of the wrist from the circle [mm]"},
            "speed_mm_s": {**_NUM, "description": "path speed eta_2^2 [mm/s]"},
        },
        "required": ["xi", "eta"],
    }),
    TOPIC_PATH_PLANE: ("cpmctl.PathPlane", {
        "type": "object",
        "properties": {
            "path": {"type": "string", "description": "the path's name in controller.yaml"},
            "x_mm": {**_NUM, "description": "wrist along Y_c1 from the centre o_c [mm]"},
            "y_mm": {**_NUM, "description": "wrist along Y_c2 from the centre o_c [mm]"},
            "z_mm": {**_NUM, "description": "wrist along Y_c3 (out of the plane) [mm]"},
            "ref_x_mm": {**_NUM, "description": "the path's point nearest the wrist, along Y_c1 [mm]"},
            "ref_y_mm": {**_NUM, "description": "the path's point nearest the wrist, along Y_c2 [mm]"},
        },
        "required": ["path", "x_mm", "y_mm", "z_mm"],
    }),
}

# topic -> schema name: the one list of the channels (the bridge test and the MCAP tests read it)
SCHEMAS: dict[str, str] = {
    TOPIC_TF: "foxglove.FrameTransforms",
    TOPIC_SCENE: "foxglove.SceneUpdate",
    TOPIC_JOINTS: "foxglove.JointStates",
    **{topic: name for topic, (name, _) in JSON_SCHEMAS.items()},
    TOPIC_LOG: "foxglove.Log",
}

_LINK_COLOR = Color(r=0.95, g=0.55, b=0.1, a=1.0)
_JOINT_COLOR = Color(r=0.2, g=0.2, b=0.25, a=1.0)
_PATH_COLOR = Color(r=0.1, g=0.6, b=1.0, a=0.9)
_TRACE_COLOR = Color(r=0.9, g=0.1, b=0.3, a=0.9)
LEVELS = {"debug": LogLevel.Debug, "info": LogLevel.Info, "warning": LogLevel.Warning, "error": LogLevel.Error}


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _p3(p) -> Point3:
    return Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


class Publisher:
    """Builds and logs the messages of every channel above into ``context``.

    ``geometry`` = (d1, a2, a3, a4) [m] of cpm.yaml; ``paths`` the circles of controller.yaml by
    name (:class:`cpmctl.paths.spec.CirclePath`). ``trace_len`` wrist points are kept for the trace.
    """

    def __init__(self, geometry: Sequence[float], paths: Mapping[str, object],
                 context: foxglove.Context | None = None, trace_len: int = 1000):
        self.geometry = tuple(float(g) for g in geometry)
        self.paths = dict(paths)
        self.context = context
        kw = {"context": context} if context is not None else {}
        self.tf = FrameTransformsChannel(TOPIC_TF, **kw)
        self.scene = SceneUpdateChannel(TOPIC_SCENE, **kw)
        self.joints = JointStatesChannel(TOPIC_JOINTS, **kw)
        self.log_channel = LogChannel(TOPIC_LOG, **kw)
        self.json = {topic: Channel(topic, schema=foxglove.Schema(name=name, encoding="jsonschema",
                                                                   data=_json_bytes(schema)),
                                    message_encoding="json", **kw)
                     for topic, (name, schema) in JSON_SCHEMAS.items()}
        self.trace: deque = deque(maxlen=trace_len)
        self.messages = 0

    # --- per sample ----------------------------------------------------------------------------
    def state(self, t_ns: int, q, qd, u, xi, eta, distance_m: float | None, path: str | None,
              scene: bool = True) -> None:
        """One sample of the arm: every channel but the log (the scene only if ``scene``)."""
        stamp = _stamp(t_ns)
        T = F.link_transforms(q, *self.geometry)
        names = (F.BASE_FRAME, *F.FRAMES)
        tfs = []
        for i, t in enumerate(T):
            x, y, z, w = F.quaternion(t[:3, :3])
            tfs.append(FrameTransform(timestamp=stamp, parent_frame_id=names[i], child_frame_id=names[i + 1],
                                      translation=Vector3(x=float(t[0, 3]), y=float(t[1, 3]), z=float(t[2, 3])),
                                      rotation=Quaternion(x=x, y=y, z=z, w=w)))
        self.tf.log(FrameTransforms(transforms=tfs), log_time=t_ns)
        self.joints.log(JointStates(timestamp=stamp, joints=[
            JointState(name=n, position=float(q[i]), velocity=float(qd[i])) for i, n in enumerate(JOINT_NAMES)]),
            log_time=t_ns)
        self._json(TOPIC_VOLTAGES, {"u": [float(v) for v in u]}, t_ns)
        xi = [float(v) for v in xi]
        eta = [float(v) for v in eta]
        self._json(TOPIC_TRANSVERSAL, {
            "xi": xi, "eta": eta, "cylinder_error_mm": xi[0] * 1e3, "plane_error_mm": xi[2] * 1e3,
            "pitch_error_deg": math.degrees(xi[4]), "speed_mm_s": eta[1] * 1e3,
            **({} if distance_m is None else {"distance_mm": float(distance_m) * 1e3})}, t_ns)
        points = F.joint_points(q, *self.geometry)
        wrist = points[3]
        self.trace.append(wrist)
        spec = self.paths.get(path) if path else None
        if spec is not None:
            x, y, z = F.in_path_plane(wrist, spec.centre, spec.frame)
            rx, ry, _ = F.in_path_plane(spec.nearest_point(wrist, 1e-9), spec.centre, spec.frame)
            self._json(TOPIC_PATH_PLANE, {"path": path, "x_mm": x * 1e3, "y_mm": y * 1e3, "z_mm": z * 1e3,
                                          "ref_x_mm": rx * 1e3, "ref_y_mm": ry * 1e3}, t_ns)
        self.messages += 4
        if scene:
            self.scene.log(self._scene(stamp, points, path), log_time=t_ns)
            self.messages += 1

    def _scene(self, stamp: Timestamp, points, path: str | None) -> SceneUpdate:
        arm = SceneEntity(
            timestamp=stamp, frame_id=F.BASE_FRAME, id="arm",
            lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.02, points=[_p3(p) for p in points],
                                 color=_LINK_COLOR)],
            spheres=[SpherePrimitive(pose=Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                               orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                     size=Vector3(x=0.04, y=0.04, z=0.04), color=_JOINT_COLOR) for p in points[1:]])
        entities = [arm]
        shown = [path] if path in self.paths else list(self.paths)
        for name in shown:
            c = self.paths[name]
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=F.BASE_FRAME, id=f"path/{name}",
                lines=[LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=0.004, scale_invariant=False,
                                     points=[_p3(p) for p in c.outline()],
                                     color=_PATH_COLOR)]))
        if len(self.trace) > 1:
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=F.BASE_FRAME, id="wrist_trace",
                lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.003,
                                     points=[_p3(p) for p in self.trace], color=_TRACE_COLOR)]))
        return SceneUpdate(entities=entities)

    # --- events --------------------------------------------------------------------------------
    def log(self, t_ns: int, level: str, message: str, name: str = "cpmctl") -> None:
        """A ``foxglove.Log`` line: ``level`` one of debug, info, warning, error."""
        self.log_channel.log(Log(timestamp=_stamp(t_ns), level=LEVELS[level], message=message, name=name),
                             log_time=t_ns)
        self.messages += 1

    def mode_change(self, t_ns: int, old: str, new: str, reason: str, active_before: bool) -> None:
        """A mode transition, at the level the daemon's journal gives it (modes.py)."""
        level = "error" if new == "FAULT" else "warning" if new == "ESTOP" or (
            new == "DISABLED" and active_before) else "info"
        self.log(t_ns, level, f"mode {old} -> {new}: {reason}", name="cpmctl.modes")

    def _json(self, topic: str, obj: dict, t_ns: int) -> None:
        self.json[topic].log(obj, log_time=t_ns)

    def close(self) -> None:
        for ch in (self.tf, self.scene, self.joints, self.log_channel, *self.json.values()):
            ch.close()


def _json_bytes(schema: dict) -> bytes:
    import json

    return json.dumps(schema, separators=(",", ":")).encode()
