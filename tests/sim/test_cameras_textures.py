"""Scene textures: deterministic, feature-rich, at a physical scale, applied from the scene file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient

from airobots.errors import SimError
from airobots.sim import textures
from airobots.sim.cameras import CameraPose, Intrinsics, render_view


@pytest.fixture(autouse=True)
def private_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("AIROBOTS_CACHE", str(tmp_path))
    return tmp_path


@pytest.mark.parametrize("name", ["checker", "wall", "mockup", "blobs"])
def test_generated_textures_are_deterministic_and_carry_features(name: str) -> None:
    a = textures.generate_texture(name, (0.7, 0.7, 0.7, 1.0))
    b = textures.generate_texture(name, (0.7, 0.7, 0.7, 1.0))
    assert a.shape == (textures.TEXTURE_PX, textures.TEXTURE_PX, 3) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    grey = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    found = cv2.goodFeaturesToTrack(grey, 500, 0.05, 4)
    assert found is not None and len(found) >= 40  # enough corners for a feature tracker
    # the PNG in the cache holds the same pixels
    png = cv2.imread(str(textures.texture_png(name, (0.7, 0.7, 0.7, 1.0))))[:, :, ::-1]
    assert np.array_equal(png, a)


def test_the_base_colour_tints_the_texture() -> None:
    red = textures.generate_texture("wall", (0.9, 0.2, 0.2, 1.0)).reshape(-1, 3).mean(axis=0)
    assert red[0] > 2 * red[1] and red[0] > 2 * red[2]


def test_unknown_names_and_missing_files_are_errors(tmp_path: Path) -> None:
    with pytest.raises(SimError, match=r"unknown texture 'marble'.*checker"):
        textures.resolve_texture("marble")
    with pytest.raises(SimError, match="does not exist"):
        textures.resolve_texture(str(tmp_path / "nope.png"))
    assert textures.resolve_texture("") is None


def parse_obj(text: str) -> tuple[np.ndarray, np.ndarray, list[list[tuple[int, int]]]]:
    v, vt, faces = [], [], []
    for line in text.splitlines():
        kind, *rest = line.split()
        if kind == "v":
            v.append([float(x) for x in rest])
        elif kind == "vt":
            vt.append([float(x) for x in rest])
        elif kind == "f":
            faces.append([(int(p.split("/")[0]) - 1, int(p.split("/")[1]) - 1) for p in rest])
    return np.array(v), np.array(vt), faces


def test_box_mesh_texture_coordinates_are_metres_over_the_tile() -> None:
    size = (0.2, 6.0, 3.0)
    v, vt, faces = parse_obj(textures.box_obj(size, tile_m=2.0))
    assert len(faces) == 12
    assert v.min(axis=0) == pytest.approx(-np.array(size) / 2)
    assert v.max(axis=0) == pytest.approx(np.array(size) / 2)
    # along every edge, the texture coordinate changes by the edge's length / tile
    for face in faces:
        for (i, ti), (j, tj) in zip(face, face[1:] + face[:1], strict=True):
            assert np.linalg.norm(vt[ti] - vt[tj]) == pytest.approx(
                np.linalg.norm(v[i] - v[j]) / 2.0
            )
    # and a PNG is spread once over each face
    _, vt_png, _ = parse_obj(textures.box_obj(size, tile_m=None))
    assert vt_png.min() == 0.0 and vt_png.max() == 1.0


def test_a_textured_box_shows_its_png_upright_and_unmirrored(tmp_path: Path) -> None:
    img = np.full((64, 64, 3), 255, np.uint8)
    img[:32, :32] = (0, 0, 255)  # BGR red in the top-left quarter
    png = tmp_path / "corner.png"
    cv2.imwrite(str(png), img)
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        vis = textures.box_visual_shape(client, [0.05, 1.0, 1.0], (1.0, 1.0, 1.0, 1.0), str(png))
        body = client.createMultiBody(0.0, -1, vis, [3.0, 0.0, 0.0])
        assert textures.apply_texture(client, body, str(png)) >= 0
        k = Intrinsics.from_vertical_fov(160, 160, 60.0, 0.05, 30.0)
        # looking north at the face's south side: up is +z, right is -y (east)
        pose = CameraPose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0))
        shot = render_view(client._client, pose, k, pb.ER_TINY_RENDERER).astype(int)
    finally:
        client.disconnect()
    red = (shot[..., 0] > 100) & (shot[..., 1] < 60)
    rows, cols = np.nonzero(red)
    assert rows.size > 100
    assert cols.mean() < 80 and rows.mean() < 80  # top left, as in the file


def test_the_default_scene_is_textured_as_its_file_says() -> None:
    from airobots.models.scene import load_scene
    from airobots.sim.world import build_scene

    scene = load_scene()
    client = BulletClient(connection_mode=pb.DIRECT)
    try:
        ids = build_scene(client, scene)
        for name in ("floor", "mockup_wall"):
            shapes = client.getVisualShapeData(ids[name])
            assert shapes and shapes[0][2] == pb.GEOM_MESH, name  # the textured OBJ box
        plain = load_scene(
            overrides={
                "box": [{"name": "plain", "size_m": [1, 1, 1], "center_ned_m": [0, 2, -0.5]}]
            }
        )
        ids = build_scene(client, plain)
        assert (
            client.getVisualShapeData(ids["plain"])[0][2] == pb.GEOM_BOX
        )  # texture "" keeps the box
    finally:
        client.disconnect()
