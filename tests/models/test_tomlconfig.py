"""The TOML <-> dataclass layer: merging, dotted overrides, writing that reads back."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

from airobots.errors import ConfigError
from airobots.models.tomlconfig import build, deep_merge, read_toml, spec, to_toml, undot


@dataclass(frozen=True, slots=True)
class Inner:
    label: str = spec("a label")
    limit: float = spec("N", default=0.0)


@dataclass(frozen=True, slots=True)
class Outer:
    inner: Inner
    flag: bool = spec("on/off")
    count: int = spec("counts", ge=0)
    items: tuple[Inner, ...] = spec("an array of tables", default=())


def test_deep_merge_merges_tables_and_replaces_the_rest() -> None:
    base = {"a": {"x": 1, "y": 2}, "l": [1, 2], "s": 1}
    merged = deep_merge(base, {"a": {"y": 3}, "l": [9]})
    assert merged == {"a": {"x": 1, "y": 3}, "l": [9], "s": 1}
    assert base["a"] == {"x": 1, "y": 2}  # inputs untouched


def test_undot() -> None:
    assert undot({"a.b.c": 1, "a.d": 2, "e": {"f.g": 3}}) == {
        "a": {"b": {"c": 1}, "d": 2},
        "e": {"f": {"g": 3}},
    }
    with pytest.raises(ConfigError, match="crosses a non-table"):
        undot({"a": 1, "a.b": 2})


def test_written_toml_reads_back_equal() -> None:
    tricky = 'quote " backslash \\ tab \t unicode é'
    obj = Outer(Inner(tricky, 1e-7), True, 3, (Inner("a"), Inner("b", -2.5)))
    text = to_toml(obj, header="a header\n\nsecond line")
    assert text.startswith("# a header\n#\n# second line\n")
    back = build(Outer, tomllib.loads(text), "text")
    assert back == obj
    assert back.inner.label == tricky and back.items[1].limit == -2.5
    with pytest.raises(ConfigError, match=r"'inner\.limit' in text must be finite"):
        build(Outer, tomllib.loads(text.replace("1e-07", "inf")), "text")


def test_build_errors_name_nested_keys() -> None:
    good = {"flag": False, "count": 1, "inner": {"label": "x"}}
    assert build(Outer, good, "f").inner.limit == 0.0
    with pytest.raises(ConfigError, match=r"missing key 'inner\.label' in f"):
        build(Outer, {**good, "inner": {}}, "f")
    with pytest.raises(ConfigError, match=r"unknown key 'items\[1\]\.lable' in f"):
        build(Outer, {**good, "items": [{"label": "a"}, {"lable": "b"}]}, "f")
    with pytest.raises(ConfigError, match=r"'items\[0\]' in f must be a table"):
        build(Outer, {**good, "items": [3]}, "f")
    with pytest.raises(ConfigError, match=r"'count' in f must be >= 0, got -1"):
        build(Outer, {**good, "count": -1}, "f")


@pytest.mark.parametrize(
    ("data", "what"),
    [
        (b"\xff\xfe\x80 = 1\n" + bytes(range(128, 256)), "not UTF-8 text"),
        (b"a = = 1\n", "Invalid value"),
    ],
)
def test_read_toml_rejects_undecodable_bytes_like_a_syntax_error(
    tmp_path: Path, data: bytes, what: str
) -> None:
    path = tmp_path / "rand.toml"
    path.write_bytes(data)
    with pytest.raises(ConfigError, match=f"is not valid TOML: {what}") as info:
        read_toml(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)
