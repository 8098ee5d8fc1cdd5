"""The review in a real browser: Rerun's web viewer, headless Chromium, at the slide."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from browser_review import (
    MISSION_VIEW,
    PATH_PIXELS,
    chromium_available,
    path_pixels,
    region_stats,
    review_screenshot,
)

from airobots.log.flight import load_flight
from airobots.viewers.compare import phases

DOCS_SHOT = Path(__file__).resolve().parents[2] / "docs" / "review-slide.png"


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.skipif(not chromium_available(), reason="no /usr/bin/chromium or playwright")
def test_demo_review_at_the_slide(demo_flight: Path, tmp_path: Path) -> None:
    flight = load_flight(demo_flight / "flight.mcap", images=False)
    times, names = phases(flight)
    k = names.index("slide")
    mid_s = (int(times[k]) + int(times[k + 1])) / 2e9  # the sim time halfway through the slide
    wait_s = float(os.environ.get("AIROBOTS_BROWSER_WAIT_S", "150"))
    shot = review_screenshot(demo_flight / "flight.rrd", tmp_path / "review.png", mid_s, wait_s)
    print(
        f"browser review: {shot.distinct_colours} colours, std {shot.std:.1f}, path pixels "
        f"{shot.planned_px} planned {shot.flown_px} flown in the 3D view; "
        f"loaded in {shot.load_s:.0f} s, {shot.total_s:.0f} s in all"
    )
    # a blank (or still loading) 3D view is one flat colour, or a few of an empty grid; the
    # loading screen's logo has hundreds, but neither path
    assert shot.distinct_colours > 200 and shot.std > 10.0
    assert shot.planned_px > PATH_PIXELS and shot.flown_px > PATH_PIXELS
    assert shot.seeked, "the view never left the end of the flight for the slide"
    if os.environ.get("AIROBOTS_UPDATE_DOCS"):
        shutil.copyfile(shot.path, DOCS_SHOT)


def test_blank_region_counts_as_blank(tmp_path: Path) -> None:
    """The non-blank check itself: a flat image fails it, a varied one passes."""
    from PIL import Image

    flat = tmp_path / "flat.png"
    Image.new("RGB", (1400, 860), (250, 250, 250)).save(flat)
    distinct, std = region_stats(flat, MISSION_VIEW)
    assert distinct == 1 and std == 0.0
    noisy = tmp_path / "noisy.png"
    rng = np.random.default_rng(1)
    Image.fromarray(rng.integers(0, 255, (860, 1400, 3), dtype=np.uint8)).save(noisy)
    distinct, std = region_stats(noisy, MISSION_VIEW)
    assert distinct > 200 and std > 10.0
    assert path_pixels(flat, MISSION_VIEW) == (0, 0)


def test_path_pixels_count_the_two_paths_colours(tmp_path: Path) -> None:
    """Drawn planned (orange) and flown (blue) paths are counted; a grey scene has neither."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (1400, 860), (200, 200, 200))
    draw = ImageDraw.Draw(img)
    draw.line([(100, 200), (700, 300)], fill=(255, 140, 0), width=3)
    draw.line([(100, 250), (700, 350)], fill=(40, 120, 255), width=2)
    draw.line([(100, 400), (700, 420)], fill=(90, 90, 90), width=5)
    png = tmp_path / "paths.png"
    img.save(png)
    planned, flown = path_pixels(png, MISSION_VIEW)
    assert planned > PATH_PIXELS and flown > PATH_PIXELS
    assert planned > flown  # the wider line
