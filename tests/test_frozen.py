"""airobots.frozen.fast_init: the same dataclass, built the same way, only cheaper."""

from __future__ import annotations

import dataclasses
import pickle
from dataclasses import dataclass, field

import pytest

from airobots.codecs.packets import Pose
from airobots.frozen import fast_init


@fast_init
@dataclass(frozen=True, slots=True)
class _Fast:
    a: float
    b: tuple[float, ...]
    c: str = "c"


@dataclass(frozen=True, slots=True)
class _Plain:
    a: float
    b: tuple[float, ...]
    c: str = "c"


def test_positional_keyword_and_default_arguments_build_what_the_dataclass_builds() -> None:
    for args, kwargs in (
        ((1.0, (2.0,)), {}),
        ((1.0,), {"b": (), "c": "x"}),
        ((), {"a": 0.5, "b": ()}),
    ):
        fast, plain = _Fast(*args, **kwargs), _Plain(*args, **kwargs)
        assert dataclasses.astuple(fast) == dataclasses.astuple(plain)
        assert repr(fast).replace("_Fast", "_Plain") == repr(plain)


def test_the_instance_stays_frozen_and_comparable() -> None:
    x = _Fast(1.0, (2.0,))
    with pytest.raises(dataclasses.FrozenInstanceError):
        x.a = 2.0  # type: ignore[misc]
    assert x == _Fast(1.0, (2.0,)) and hash(x) == hash(_Fast(1.0, (2.0,)))
    assert dataclasses.replace(x, c="d") == _Fast(1.0, (2.0,), "d")
    assert pickle.loads(pickle.dumps(x)) == x


def test_wrong_arguments_fail_as_with_the_dataclass() -> None:
    with pytest.raises(TypeError):
        _Fast(1.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        _Fast(1.0, (), "c", "extra")  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        _Fast(1.0, (), d=1)  # type: ignore[call-arg]


def test_packets_use_it() -> None:
    assert Pose.__init__.__qualname__ == "Pose.__init__"
    assert Pose.__init__.__code__.co_filename == "<string>"
    assert (
        Pose(1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 7).pack()
        == Pose.unpack(Pose(1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 7).pack()).pack()
    )


def test_dataclasses_it_cannot_reproduce_are_refused() -> None:
    @dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclass(slots=True)
    class NotFrozen:
        a: int

    @dataclass(frozen=True, slots=True)
    class Factory:
        a: list[int] = field(default_factory=list)

    @dataclass(frozen=True, slots=True)
    class PostInit:
        a: int

        def __post_init__(self) -> None:
            pass

    @dataclass(frozen=True, slots=True, kw_only=True)
    class KwOnly:
        a: int

    for cls in (NoSlots, NotFrozen, Factory, PostInit, KwOnly):
        with pytest.raises(TypeError, match="fast_init"):
            fast_init(cls)
