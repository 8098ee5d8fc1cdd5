"""Scene textures: generated feature-rich images and box meshes that show them at a physical scale.

A scene object's `texture` (airobots/data/scene/arena.toml) is "" (plain
rgba), a generated name, or a `.png` path. Generated textures are drawn with
numpy and OpenCV from a fixed seed, so every run and every machine sees the
same pixels; each covers a physical tile (`tile_m`) and repeats, so features
keep their size on a 10 m wall and on a 2 m panel:

- `checker`: 1 m checkerboard (8 x 8 cells a tile) with seeded speckle, so no two
  cells look alike to an optical-flow or feature tracker;
- `wall` (alias `bricks`): a running-bond brick wall, 0.4 x 0.2 m bricks with
  mortar joints and per-brick shade;
- `mockup` (alias `concrete`): concrete-like noise with dark stains, a few cracks
  and ArUco-like 6 x 6 square markers, 0.36 m, about a dozen to the 2.5 m tile;
- `blobs`: random ellipses of many sizes.

The base colour is the object's rgba, baked into the image; the object
itself is then drawn white, so the scene file's colours still hold.

PyBullet's own box visual has no texture coordinates, so a textured box is
drawn as an OBJ mesh written here, whose texture coordinates are metres /
`tile_m` (PNG files: 0..1 on every face, the image stretched once per face).
Images and meshes go to a cache directory (`$AIROBOTS_CACHE`, else
`~/.cache/airobots`, else the temporary directory), named by content.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from airobots.errors import SimError

Rgba = tuple[float, float, float, float]
Image = NDArray[np.uint8]
TEXTURE_PX = 512  # side of every generated image, px
TEXTURE_VERSION = 2  # bump when a generator changes, so caches refresh
WHITE: Rgba = (1.0, 1.0, 1.0, 1.0)


def cache_dir() -> Path:
    """A writable directory for generated images and meshes."""
    env = os.environ.get("AIROBOTS_CACHE")
    candidates = [Path(env)] if env else []
    candidates += [
        Path.home() / ".cache" / "airobots",
        Path(tempfile.gettempdir()) / "airobots-cache",
    ]
    for candidate in candidates:
        path = candidate / "textures"
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    raise SimError(f"no writable cache directory among {[str(c) for c in candidates]}")


def _write_atomic(path: Path, data: bytes) -> None:
    """Write via a private temporary file and rename, so parallel writers never see half a file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


# -- generators: (rng, size_px, base rgb 0..1) -> RGB uint8 image -----------------------------


def _shade(base: NDArray[np.float64], factor: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Multiply a base colour by a shade (scalar or HxW), clipped to 0..1; HxWx3."""
    f = np.asarray(factor, dtype=np.float64)
    shaded = f[..., None] * base if f.ndim else f * base
    return np.asarray(np.clip(shaded, 0.0, 1.0), dtype=np.float64)


def _to_u8(img: NDArray[np.float64]) -> Image:
    return np.asarray(np.round(np.clip(img, 0.0, 1.0) * 255.0), dtype=np.uint8)


def _wrap_blur(img: NDArray[np.float64], sigma_px: float) -> NDArray[np.float64]:
    """Gaussian blur of a square image that wraps at the edges (in the Fourier domain), so
    the texture tiles without seams."""
    f = np.fft.fftfreq(img.shape[0])
    gain = np.exp(-2.0 * (np.pi * sigma_px) ** 2 * (f[:, None] ** 2 + f[None, :] ** 2))
    return np.real(np.fft.ifft2(np.fft.fft2(img) * gain))


def _smooth_noise(
    rng: np.random.Generator, n: int, scales_px: Sequence[float]
) -> NDArray[np.float64]:
    """Sum of blurred white noise at several scales, zero mean, unit std; wraps at the edges."""
    total = np.zeros((n, n))
    for s in scales_px:
        layer = _wrap_blur(rng.standard_normal((n, n)), s)
        total += layer / (layer.std() + 1e-12)
    return (total - total.mean()) / (total.std() + 1e-12)


def _checker(rng: np.random.Generator, n: int, base: NDArray[np.float64]) -> Image:
    cells = 8
    idx = (np.arange(n) * cells) // n
    parity = (idx[:, None] + idx[None, :]) % 2
    shade = np.where(parity == 0, 1.35, 0.55) + 0.04 * _smooth_noise(rng, n, (1.0, 4.0))
    img = _shade(base, shade)
    for _ in range(220):  # speckle: small dots make every cell unique
        c = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        grey = float(rng.uniform(0.1, 1.0))
        cv2.circle(img, c, int(rng.integers(2, 6)), (grey, grey, grey), -1, cv2.LINE_AA)
    return _to_u8(img)


def _bricks(rng: np.random.Generator, n: int, base: NDArray[np.float64]) -> Image:
    rows, per_row = 10, 5  # a 2 m tile: 0.2 m courses, 0.4 m bricks
    h, w = n // rows, n // per_row
    mortar = max(2, n // 100)
    shade = np.full((n, n), 0.55)
    for r in range(rows):
        offset = (w // 2) * (r % 2)
        for k in range(-1, per_row + 1):
            x0, y0 = k * w + offset + mortar // 2, r * h + mortar // 2
            f = float(rng.uniform(0.85, 1.2))
            xs = np.arange(x0, x0 + w - mortar) % n
            shade[y0 : y0 + h - mortar, :][:, xs] = f
    shade += 0.06 * _smooth_noise(rng, n, (1.0, 3.0))
    return _to_u8(_shade(base, shade))


def _aruco_like(rng: np.random.Generator, cells: int = 6) -> NDArray[np.float64]:
    """A black-bordered cells x cells binary marker (inner bits random), 0 black 1 white."""
    bits = np.zeros((cells, cells))
    inner = rng.integers(0, 2, size=(cells - 2, cells - 2)).astype(np.float64)
    inner[0, 0], inner[-1, -1] = 1.0, 0.0  # breaks rotational symmetry: the marker has an up
    bits[1:-1, 1:-1] = inner
    return bits


def _mockup(rng: np.random.Generator, n: int, base: NDArray[np.float64]) -> Image:
    shade = 1.0 + 0.10 * _smooth_noise(rng, n, (1.0, 6.0, 24.0))
    stains = np.zeros((n, n))
    for _ in range(14):
        c = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        axes = (int(rng.integers(6, 30)), int(rng.integers(4, 20)))
        depth = float(rng.uniform(0.15, 0.35))
        cv2.ellipse(stains, c, axes, float(rng.uniform(0, 180)), 0, 360, depth, -1, cv2.LINE_AA)
    shade -= _wrap_blur(stains, 3.0)
    img = _shade(base, shade)
    for _ in range(4):  # cracks: random walks
        p = rng.uniform(0, n, size=2)
        heading = rng.uniform(0, 2 * np.pi)
        pts = [p.copy()]
        for _ in range(int(rng.integers(15, 40))):
            heading += rng.normal(0.0, 0.35)
            p = p + 6.0 * np.array([np.cos(heading), np.sin(heading)])
            pts.append(p.copy())
        poly = np.asarray(pts, dtype=np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [poly], False, (0.15, 0.14, 0.13), 1, cv2.LINE_AA)
    grid, size = 4, n // 7  # a 4 x 4 grid (0.625 m pitch) of markers a seventh of the tile wide
    pitch = n // grid
    for gy in range(grid):
        for gx in range(grid):
            if rng.uniform() < 0.25:
                continue
            marker = cv2.resize(_aruco_like(rng), (size, size), interpolation=cv2.INTER_NEAREST)
            x0 = gx * pitch + (pitch - size) // 2 + int(rng.integers(-8, 9))
            y0 = gy * pitch + (pitch - size) // 2 + int(rng.integers(-8, 9))
            pad = max(2, size // 8)  # a white quiet zone around the marker
            img[y0 - pad : y0 + size + pad, x0 - pad : x0 + size + pad] = 0.95
            img[y0 : y0 + size, x0 : x0 + size] = 0.05 + 0.9 * marker[..., None]
    return _to_u8(img)


def _blobs(rng: np.random.Generator, n: int, base: NDArray[np.float64]) -> Image:
    img = _shade(base, 1.0 + 0.05 * _smooth_noise(rng, n, (2.0,)))
    for _ in range(160):
        c = (int(rng.integers(0, n)), int(rng.integers(0, n)))
        r = float(rng.uniform(3, 28)) * float(rng.uniform(0.3, 1.0))
        axes = (max(1, int(r)), max(1, int(r * rng.uniform(0.4, 1.0))))
        colour = tuple(float(v) for v in rng.uniform(0.0, 1.0, 3))
        cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, colour, -1, cv2.LINE_AA)
    return _to_u8(img)


@dataclass(frozen=True, slots=True)
class GeneratedTexture:
    """A texture this module draws: its generator and the physical size of one image, m."""

    name: str
    tile_m: float
    draw: Callable[[np.random.Generator, int, NDArray[np.float64]], Image]


GENERATED: dict[str, GeneratedTexture] = {
    t.name: t
    for t in (
        GeneratedTexture("checker", 8.0, _checker),
        GeneratedTexture("wall", 2.0, _bricks),
        GeneratedTexture("bricks", 2.0, _bricks),
        GeneratedTexture("mockup", 2.5, _mockup),
        GeneratedTexture("concrete", 2.5, _mockup),
        GeneratedTexture("blobs", 2.0, _blobs),
    )
}


def _generator(name: str) -> GeneratedTexture:
    try:
        return GENERATED[name]
    except KeyError:
        known = ", ".join(sorted(GENERATED))
        raise SimError(
            f"unknown texture {name!r}: expected a .png path or one of {known}"
        ) from None


def generate_texture(name: str, rgba: Rgba = WHITE, size_px: int = TEXTURE_PX) -> Image:
    """The generated texture `name` as an RGB image (size_px x size_px x 3, uint8, rows top down).

    `rgba` is the base colour (0..1); the seed is fixed per generator (aliases
    draw the same image), so the same call gives the same pixels everywhere.
    """
    gen = _generator(name)
    rng = np.random.default_rng(zlib.crc32(gen.draw.__name__.encode()))
    base = np.asarray(rgba[:3], dtype=np.float64)
    return gen.draw(rng, size_px, base)


def texture_png(name: str, rgba: Rgba = WHITE, size_px: int = TEXTURE_PX) -> Path:
    """Path of the generated texture's PNG in the cache (drawn on first use)."""
    _generator(name)
    colour = "".join(f"{round(c * 255):02x}" for c in rgba[:3])
    path = cache_dir() / f"{name}-{colour}-{size_px}-v{TEXTURE_VERSION}.png"
    if not path.is_file():
        img = generate_texture(name, rgba, size_px)
        ok, data = cv2.imencode(".png", img[:, :, ::-1])
        if not ok:
            raise SimError(f"OpenCV cannot encode the texture {name!r}")
        _write_atomic(path, data.tobytes())
    return path


@dataclass(frozen=True, slots=True)
class ResolvedTexture:
    """An image file and how it maps: `tile_m` metres per repeat, None = once per face."""

    path: Path
    tile_m: float | None


def resolve_texture(texture: str, rgba: Rgba = WHITE) -> ResolvedTexture | None:
    """The image behind a scene `texture` value; None for "" (plain colour)."""
    if not texture:
        return None
    if texture.lower().endswith(".png"):
        path = Path(texture)
        if not path.is_file():
            raise SimError(f"texture file {path} does not exist")
        return ResolvedTexture(path, None)
    return ResolvedTexture(texture_png(texture, rgba), _generator(texture).tile_m)


# -- box meshes with texture coordinates ----------------------------------------------------

# each face: outward normal (axis, sign), then its (right, up) axes seen from outside:
# right = up x normal; side faces have up +z, the top and bottom faces up -x and +x
_FACES = (
    (0, +1.0, (1, +1.0), (2, +1.0)),
    (0, -1.0, (1, -1.0), (2, +1.0)),
    (1, +1.0, (0, -1.0), (2, +1.0)),
    (1, -1.0, (0, +1.0), (2, +1.0)),
    (2, +1.0, (1, +1.0), (0, -1.0)),
    (2, -1.0, (1, +1.0), (0, +1.0)),
)


def box_obj(size_m: Sequence[float], tile_m: float | None) -> str:
    """Wavefront OBJ of a box (full edge lengths, m) centred on the origin, with normals and
    texture coordinates: metres / `tile_m` along each face, or 0..1 per face when None.

    On every face, u runs to the viewer's right and v upward, seen from outside
    (side faces: up is +z), so images are never mirrored.
    """
    half = [0.5 * float(s) for s in size_m]
    lines: list[str] = []
    faces: list[str] = []
    for f, (axis, sign, (ra, rs), (ua, us)) in enumerate(_FACES):
        normal = [0.0, 0.0, 0.0]
        normal[axis] = sign
        lines.append(f"vn {normal[0]:g} {normal[1]:g} {normal[2]:g}")
        corners: list[int] = []
        for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = [0.0, 0.0, 0.0]
            p[axis] = sign * half[axis]
            p[ra] = rs * du * half[ra]
            p[ua] = us * dv * half[ua]
            if tile_m is None:
                u, v = (du + 1) / 2.0, (dv + 1) / 2.0
            else:
                u, v = (du + 1) * half[ra] / tile_m, (dv + 1) * half[ua] / tile_m
            lines.append(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}")
            lines.append(f"vt {u:.9g} {v:.9g}")
            corners.append(4 * f + len(corners) + 1)
        a, b, c, d = corners
        n = f + 1
        faces.append(f"f {a}/{a}/{n} {b}/{b}/{n} {c}/{c}/{n}")
        faces.append(f"f {a}/{a}/{n} {c}/{c}/{n} {d}/{d}/{n}")
    return "\n".join(lines + faces) + "\n"


def box_obj_path(size_m: Sequence[float], tile_m: float | None) -> Path:
    """The cached OBJ file of `box_obj(size_m, tile_m)`."""
    text = box_obj(size_m, tile_m)
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    path = cache_dir() / f"box-{digest}.obj"
    if not path.is_file():
        _write_atomic(path, text.encode())
    return path


def box_visual_shape(
    client: object,
    half_extents_m: Sequence[float],
    rgba: Rgba,
    texture: str,
    frame_position_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> int:
    """A box visual shape on `client` (a BulletClient): PyBullet's plain box for texture "",
    else the textured OBJ box, drawn white (the colour is in the image). Returns its id."""
    create = client.createVisualShape  # type: ignore[attr-defined]
    resolved = resolve_texture(texture, rgba)
    if resolved is None:
        return int(
            create(
                pb.GEOM_BOX,
                halfExtents=list(half_extents_m),
                rgbaColor=list(rgba),
                visualFramePosition=list(frame_position_m),
            )
        )
    size = [2.0 * h for h in half_extents_m]
    return int(
        create(
            pb.GEOM_MESH,
            fileName=str(box_obj_path(size, resolved.tile_m)),
            rgbaColor=[1.0, 1.0, 1.0, rgba[3]],
            visualFramePosition=list(frame_position_m),
        )
    )


def apply_texture(client: object, body_id: int, texture: str, rgba: Rgba = WHITE) -> int:
    """Load the scene `texture` and put it on every visual of `body_id`'s base; returns the
    texture id, -1 for "" (nothing to do). Boxes need `box_visual_shape`'s mesh to show it."""
    resolved = resolve_texture(texture, rgba)
    if resolved is None:
        return -1
    tex = int(client.loadTexture(str(resolved.path)))  # type: ignore[attr-defined]
    if tex < 0:
        raise SimError(f"PyBullet cannot load the texture {resolved.path}")
    client.changeVisualShape(body_id, -1, textureUniqueId=tex)  # type: ignore[attr-defined]
    return tex
