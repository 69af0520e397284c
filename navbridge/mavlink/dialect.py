"""The one place that chooses the MAVLink dialect.

ardupilotmega is a superset of common and carries MAG_CAL_PROGRESS, which common does not;
importing the v20 module directly makes every message MAVLink 2 without MAVLINK20 in the
environment.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAVLinkMessage = mavlink.MAVLink_message

# STATUSTEXT severities as people read them: 4 -> "WARNING".
SEVERITY_NAMES: dict[int, str] = {
    value: entry.name.removeprefix("MAV_SEVERITY_")
    for value, entry in mavlink.enums["MAV_SEVERITY"].items()
    if entry.name.startswith("MAV_SEVERITY_") and not entry.name.endswith("_ENUM_END")
}

__all__ = ["SEVERITY_NAMES", "MAVLinkMessage", "constructor", "mavlink"]


def constructor(cls: type[MAVLinkMessage]) -> Callable[..., MAVLinkMessage]:
    """A function taking ``cls``'s arguments and returning what ``cls(...)`` returns, made
    without running pymavlink's two-level ``__init__`` (its base sets ten attributes, one of
    them a new header object, through two Python calls): the message is created empty and each
    attribute ``__init__`` would set is stored directly, in the same order, with the same value.

    Generated from an instance ``cls`` itself built, so nothing is restated here. The header and
    the empty message buffer such an instance starts with are shared by the messages of one
    class: pymavlink's ``pack`` replaces both rather than changing them, and nothing else writes
    them. A class whose ``__init__`` does more than store its arguments (char fields keep their
    raw bytes besides the text) is returned as it is, to be called as usual.
    """
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    names = [p.name for p in params]
    if set(names) != set(cls.fieldnames):
        return cls
    marks = [object() for _ in names]
    try:
        proto = cls(*marks)
    except Exception:  # an __init__ that looks at its arguments: not one to shortcut
        return cls
    state = vars(proto)
    if any(state.get(name) is not mark for name, mark in zip(names, marks, strict=True)):
        return cls
    # The generated code's own names end in "__", which no MAVLink field does.
    if any(key.endswith("__") or not key.isidentifier() for key in state):
        return cls
    namespace: dict[str, Any] = {"new__": object.__new__, "cls__": cls}
    signature: list[str] = []
    for p in params:
        if p.default is inspect.Parameter.empty:
            signature.append(p.name)
        else:
            namespace[f"{p.name}_default__"] = p.default
            signature.append(f"{p.name}={p.name}_default__")
    lines = [f"def make({', '.join(signature)}):", "    msg__ = new__(cls__)"]
    for key, value in state.items():
        if key in names:
            lines.append(f"    msg__.{key} = {key}")
        else:
            namespace[f"{key}_base__"] = value
            lines.append(f"    msg__.{key} = {key}_base__")
    lines.append("    return msg__")
    exec("\n".join(lines), namespace)  # source generated from the class's own instance
    make: Callable[..., MAVLinkMessage] = namespace["make"]
    make.__qualname__ = make.__name__ = f"make_{cls.msgname.lower()}"
    return make
