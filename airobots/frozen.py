"""A cheaper `__init__` for the frozen, slotted dataclasses built every control period.

A frozen dataclass's generated `__init__` sets each field through
`object.__setattr__(self, name, value)` (its own `__setattr__` refuses):
~0.35 us a field on this project's machines, 2.9 us for a 4-field record,
5 us for an 8-field packet. The loop builds a few dozen a period (packets,
telemetry, references, commands), which was a fifth of the ground station's
period. `fast_init` replaces that `__init__` by one that sets each slot
through its member descriptor (`Cls.field.__set__`, what `object.__setattr__`
reaches in the end): the same fields, defaults and frozen instance, ~3.5x
cheaper to build. Everything else of the dataclass (eq, repr, hash, pickling,
`dataclasses.replace`, the refusal of assignment) is left as generated.
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T")


def fast_init(cls: type[T]) -> type[T]:
    """Class decorator, over `@dataclass(frozen=True, slots=True)`: the same `__init__`
    (positional or keyword, the same defaults), setting the slots by their descriptors.

    Raises TypeError for a dataclass it cannot reproduce exactly: not frozen and
    slotted, a `__post_init__`, a default factory, an init-only or keyword-only field.
    """
    params = getattr(cls, "__dataclass_params__", None)
    if params is None or not params.frozen or "__slots__" not in cls.__dict__:
        raise TypeError(f"fast_init needs a frozen, slotted dataclass, got {cls.__name__}")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"fast_init: {cls.__name__} has a __post_init__")
    namespace: dict[str, Any] = {}
    args, body = [], []
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if not f.init or f.kw_only or f.default_factory is not dataclasses.MISSING:
            raise TypeError(f"fast_init: {cls.__name__}.{f.name} is not a plain init field")
        if f.default is dataclasses.MISSING:
            args.append(f.name)
        else:
            namespace[f"_d_{f.name}"] = f.default
            args.append(f"{f.name}=_d_{f.name}")
        namespace[f"_s_{f.name}"] = cls.__dict__[f.name].__set__
        body.append(f"    _s_{f.name}(self, {f.name})\n")
    source = f"def __init__(self, {', '.join(args)}):\n" + ("".join(body) or "    pass\n")
    exec(source, namespace)
    init = namespace["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    init.__annotations__ = dict(cls.__init__.__annotations__)
    cls.__init__ = init  # type: ignore[method-assign]
    return cls
