"""docs/architecture.md's module map names every module of the tree, and only those."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAP_LINE = re.compile(r"^- `([\w/]+)`: ")


def _map() -> dict[Path, set[str]]:
    """Package folder -> the module names its map entry lists."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## Module map", 1)[1].split("\n## ", 1)[0]
    entries = re.split(r"^(?=- `)", section, flags=re.M)
    out: dict[Path, set[str]] = {}
    for entry in entries:
        m = MAP_LINE.match(entry)
        if m is None:
            continue
        name = m.group(1).rstrip("/")
        folder = ROOT / name if name.startswith("airobots") else ROOT / "airobots" / name
        body = re.sub(r"\([^)]*\)", "", entry[m.end() :])  # what a module does, in brackets
        out[folder] = set(re.findall(r"`(\w+)`", body))
    return out


def _modules(folder: Path) -> set[str]:
    return {p.stem for p in folder.glob("*.py") if p.stem not in ("__init__", "__main__")}


def test_every_package_and_module_is_in_the_map() -> None:
    listed = _map()
    packages = {ROOT / "airobots", ROOT / "airobots_cli"} | {
        p.parent for p in (ROOT / "airobots").rglob("__init__.py") if "data" not in p.parts
    }
    assert packages <= set(listed), sorted(str(p.relative_to(ROOT)) for p in packages - set(listed))
    for folder, names in listed.items():
        real = _modules(folder)
        rel = folder.relative_to(ROOT)
        assert real - names == set(), f"{rel}: not in docs/architecture.md: {sorted(real - names)}"
        assert names - real == set(), f"{rel}: no such module: {sorted(names - real)}"
