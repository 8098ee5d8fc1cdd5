"""Scene geometry in the log, as `foxglove.SceneUpdate` on /scene, so that Foxglove's 3D panel
shows the flight without our replay: the scene's boxes (the mock-up wall), the planned path,
the waypoints with their labels, and the flown path as it grows.

Everything is in the log's z-up world frame (`layout.WORLD_FRAME`, NWU): NED positions are
turned with (x, -y, -z). Entities never expire (lifetime 0); each update replaces the entity
of the same id, so the flown path is re-sent whole, once a second of flight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from airobots.log import layout
from airobots.models.scene import Scene
from airobots.recorder.flight_recorder import FlightRecorder

SCHEMA = "foxglove.SceneUpdate"
FLOWN_EVERY_NS = 1_000_000_000  # the flown path is re-published once a second of flight
FLOWN_MIN_STEP_M = 0.01  # a flown vertex only once the vehicle moved this far
PLANNED_RGBA = (1.0, 0.55, 0.0, 1.0)
FLOWN_RGBA = (0.16, 0.47, 1.0, 1.0)
WAYPOINT_RGBA = (1.0, 0.24, 0.24, 1.0)


# LinePrimitive.points entries: key, length, then Point3's x, y, z as keyed doubles
_POINTS_KEY = (LinePrimitive.DESCRIPTOR.fields_by_name["points"].number << 3) | 2
_POINT_WIRE = np.dtype(
    [("key", "u1"), ("size", "u1")]
    + [(k, t) for axis in "xyz" for k, t in ((f"k{axis}", "u1"), (axis, "<f8"))]
)
_POINT_SIZE = _POINT_WIRE.itemsize - 2
assert _POINTS_KEY < 0x80 and _POINT_SIZE < 0x80  # one-byte varints


def _zup(pos_ned_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
    p = np.asarray(pos_ned_m, dtype=np.float64).reshape(-1, 3)
    return np.stack([p[:, 0], -p[:, 1], -p[:, 2]], axis=-1)


def _entity(update: SceneUpdate, entity_id: str, time_ns: int) -> SceneEntity:
    e = update.entities.add(id=entity_id, frame_id=layout.WORLD_FRAME)
    e.timestamp.FromNanoseconds(time_ns)
    return e


def _line(
    update: SceneUpdate,
    entity_id: str,
    time_ns: int,
    pos_ned_m: npt.ArrayLike,
    rgba: Sequence[float],
    thickness_m: float,
) -> None:
    e = _entity(update, entity_id, time_ns)
    line = e.lines.add(type=0, thickness=thickness_m, scale_invariant=False)  # LINE_STRIP
    line.pose.orientation.w = 1.0
    line.color.r, line.color.g, line.color.b, line.color.a = rgba
    # the points as their wire bytes, made by numpy and parsed in one call: the flown path
    # is re-sent whole every second, and points.add() a vertex was most of a demo period's
    # recorder cost by the end of the flight. The parsed message is the same (proto3 drops
    # the zeros again when it serializes)
    p = _zup(pos_ned_m)
    wire = np.empty(len(p), dtype=_POINT_WIRE)
    wire["key"], wire["size"] = _POINTS_KEY, _POINT_SIZE
    wire["kx"], wire["ky"], wire["kz"] = 0x09, 0x11, 0x19  # fields 1-3, 64-bit
    wire["x"], wire["y"], wire["z"] = p[:, 0], p[:, 1], p[:, 2]
    line.MergeFromString(wire.tobytes())


def scene_update(
    time_ns: int,
    scene: Scene | None = None,
    planned_ned_m: npt.ArrayLike | None = None,
    waypoints_ned_m: npt.ArrayLike | None = None,
    waypoint_labels: Sequence[str] = (),
    flown_ned_m: npt.ArrayLike | None = None,
) -> bytes:
    """One serialized foxglove.SceneUpdate with the parts given (m, NED; time in ns)."""
    update = SceneUpdate()
    if scene is not None and scene.box:
        e = _entity(update, "scene/boxes", time_ns)
        for box in scene.box:
            (x, y, z) = _zup(box.center_ned_m)[0]
            cube = e.cubes.add()
            cube.pose.position.x, cube.pose.position.y, cube.pose.position.z = x, y, z
            # yaw about NED down is the negative yaw about z up
            cube.pose.orientation.z = math.sin(-box.yaw_rad / 2)
            cube.pose.orientation.w = math.cos(-box.yaw_rad / 2)
            cube.size.x, cube.size.y, cube.size.z = box.size_m
            r, g, b, _ = box.rgba
            cube.color.r, cube.color.g, cube.color.b, cube.color.a = r, g, b, 0.8
    if planned_ned_m is not None and len(_zup(planned_ned_m)):
        _line(update, "plan/path", time_ns, planned_ned_m, PLANNED_RGBA, 0.015)
    if waypoints_ned_m is not None and len(_zup(waypoints_ned_m)):
        e = _entity(update, "plan/waypoints", time_ns)
        labels = list(waypoint_labels)
        for k, (x, y, z) in enumerate(_zup(waypoints_ned_m)):
            sphere = e.spheres.add()
            sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = x, y, z
            sphere.pose.orientation.w = 1.0
            sphere.size.x = sphere.size.y = sphere.size.z = 0.08
            sphere.color.r, sphere.color.g, sphere.color.b, sphere.color.a = WAYPOINT_RGBA
            if k < len(labels):
                text = e.texts.add(text=labels[k], billboard=True, font_size=14.0)
                text.scale_invariant = True
                text.pose.position.x, text.pose.position.y = x, y
                text.pose.position.z = z + 0.1
                text.pose.orientation.w = 1.0
                text.color.r = text.color.g = text.color.b = text.color.a = 1.0
    if flown_ned_m is not None and len(_zup(flown_ned_m)) >= 2:
        _line(update, "flight/flown", time_ns, flown_ned_m, FLOWN_RGBA, 0.012)
    return update.SerializeToString()


class SceneGeometry:
    """Publishes the scene geometry of one flight into a recorder: `start` with the scene and
    the plan, `step` with each flown position (the path goes out once a second of flight),
    `finish` with the whole flown path."""

    def __init__(self, recorder: FlightRecorder) -> None:
        self.recorder = recorder
        self._flown: list[tuple[float, float, float]] = []
        self._next_sim_ns: int | None = None
        self.published = 0

    def _publish(self, time_ns: int, data: bytes) -> None:
        self.recorder.publish(layout.TOPIC_SCENE, SCHEMA, time_ns, data)
        self.published += 1

    def start(
        self,
        time_ns: int,
        scene: Scene,
        planned_ned_m: npt.ArrayLike,
        waypoints_ned_m: npt.ArrayLike,
        waypoint_labels: Sequence[str],
    ) -> None:
        """The scene's boxes, the planned path and the waypoints (log time `time_ns`)."""
        self._publish(
            time_ns, scene_update(time_ns, scene, planned_ned_m, waypoints_ned_m, waypoint_labels)
        )

    def step(self, time_ns: int, sim_ns: int, pos_ned_m: Sequence[float]) -> None:
        """One flown position (NED, m) at sim time `sim_ns`, received at log time `time_ns`."""
        p = (float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2]))
        if not self._flown or math.dist(p, self._flown[-1]) >= FLOWN_MIN_STEP_M:
            self._flown.append(p)
        if self._next_sim_ns is None:
            self._next_sim_ns = sim_ns + FLOWN_EVERY_NS
        elif sim_ns >= self._next_sim_ns:
            self._next_sim_ns = sim_ns + FLOWN_EVERY_NS
            self._publish(time_ns, scene_update(time_ns, flown_ned_m=self._flown))

    def finish(self, time_ns: int) -> None:
        """The whole flown path, once more at the end."""
        if len(self._flown) >= 2:
            self._publish(time_ns, scene_update(time_ns, flown_ned_m=self._flown))
