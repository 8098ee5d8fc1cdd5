"""The /scene geometry's lines: every vertex reads back as given (NED -> z-up)."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from airobots.recorder.scene_geometry import scene_update


def test_flown_path_points_read_back_exactly() -> None:
    rng = np.random.default_rng(3)
    flown = [tuple(p) for p in rng.normal(size=(300, 3))] + [(0.0, -0.0, 1.5), (0.0, 0.0, 0.0)]
    update = SceneUpdate()
    update.ParseFromString(scene_update(7, flown_ned_m=flown))
    (entity,) = update.entities
    assert entity.id == "flight/flown"
    (line,) = entity.lines
    got = [(p.x, p.y, p.z) for p in line.points]
    assert got == [(x, -y, -z) for x, y, z in flown]
    assert line.thickness == 0.012 and line.pose.orientation.w == 1.0


def test_lines_beside_other_fields_keep_them() -> None:
    plan = [(0.0, 0.0, -1.0), (1.0, 0.5, -1.2)]
    update = SceneUpdate()
    update.ParseFromString(scene_update(9, planned_ned_m=plan, flown_ned_m=plan))
    assert [e.id for e in update.entities] == ["plan/path", "flight/flown"]
    for e in update.entities:
        assert e.timestamp.ToNanoseconds() == 9
        assert [(p.x, p.y, p.z) for p in e.lines[0].points] == [(0.0, 0.0, 1.0), (1.0, -0.5, 1.2)]
        assert e.lines[0].color.a == 1.0
