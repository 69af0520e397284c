"""Frame layouts as data.

Every payload is declared once, as the fields of a dataclass (see ``frames.py``), each field
carrying a :class:`FieldSpec`: its wire type, the scale that turns the raw number into the
declared unit, the unit, and since which frame length it exists. Everything else derives from
that declaration: payload offsets, the ``struct`` formats used to decode and encode, the JSON and
CSV field names, and the field table in the docs (``python -m navbridge.nav.layout``).

Decoded values are in the declared unit: ``value = raw * scale``. Angles are radians, except
latitude and longitude, which stay in degrees as every consumer wants them.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

# Wire type -> (struct code, size in bytes). Arrays are written "U8[10]".
WIRE_TYPES: dict[str, tuple[str, int]] = {
    "U8": ("B", 1),
    "S8": ("b", 1),
    "U16": ("H", 2),
    "S16": ("h", 2),
    "U32": ("I", 4),
    "S32": ("i", 4),
    "F32": ("f", 4),
}

SPEC_KEY = "navbridge.spec"


@dataclass(frozen=True, slots=True)
class FieldSpec:
    """How one payload field is laid out on the wire and what it means."""

    wire: str
    unit: str = ""
    scale: float = 1.0
    doc: str = ""
    since: int = 0  # the shortest frame length (N) that carries this field; 0 = always

    @property
    def struct_code(self) -> str:
        if self.wire.endswith("]"):
            base, count = self.wire[:-1].split("[")
            if base != "U8":
                raise ValueError(f"only U8 arrays are supported, not {self.wire}")
            return f"{int(count)}s"
        return WIRE_TYPES[self.wire][0]

    @property
    def size(self) -> int:
        return struct.calcsize("<" + self.struct_code)

    @property
    def divisor(self) -> float | None:
        """The exact reciprocal of a decimal scale (100 for 0.01, 1e7 for 1e-7), else None.

        Dividing by it gives the decimal value: 48828 / 100 is 488.28, where 48828 * 0.01 is
        488.28000000000003. Other scales (degrees to radians) multiply.
        """
        if self.scale == 1.0:
            return None
        reciprocal = round(1.0 / self.scale)
        if reciprocal > 1 and math.isclose(reciprocal * self.scale, 1.0, rel_tol=1e-12):
            return float(reciprocal)
        return None

    def to_unit(self, raw: Any) -> Any:
        """The raw wire value in the declared unit (what decoding yields)."""
        if self.scale == 1.0:
            return raw
        divisor = self.divisor
        return raw / divisor if divisor is not None else raw * self.scale


def spec(wire: str, unit: str = "", scale: float = 1.0, doc: str = "", since: int = 0) -> Any:
    """A dataclass field declaring one payload field (use as the field's default)."""
    meta = {SPEC_KEY: FieldSpec(wire, unit, scale, doc, since)}
    if since:
        # Fields added by later firmware are None in frames that do not carry them.
        return dataclasses.field(default=None, metadata=meta)
    return dataclasses.field(metadata=meta)


@dataclass(frozen=True, slots=True)
class LayoutField:
    name: str
    spec: FieldSpec
    offset: int  # in the payload; add 4 for the offset in the frame


class Layout:
    """The payload layout of one frame type, derived from a dataclass declaration."""

    def __init__(self, cls: type) -> None:
        self.cls = cls
        fields: list[LayoutField] = []
        offset = 0
        for f in dataclasses.fields(cls):
            fs = f.metadata.get(SPEC_KEY)
            if fs is None:
                continue
            fields.append(LayoutField(f.name, fs, offset))
            offset += fs.size
        self.fields: tuple[LayoutField, ...] = tuple(fields)
        self.size = offset
        self.names: tuple[str, ...] = tuple(f.name for f in fields)
        self._plans: dict[int, _Plan] = {}
        # frame length -> its plan's builder, for the one lookup ``build`` makes per frame.
        self._builders: dict[int, Callable[[Any, int], Any]] = {}

    def __iter__(self) -> Iterator[LayoutField]:
        return iter(self.fields)

    def payload_size(self, frame_length: int) -> int:
        """Bytes of payload this layout decodes from a frame of ``frame_length``."""
        return self._plan(frame_length).size

    def fields_for(self, frame_length: int) -> tuple[LayoutField, ...]:
        return self._plan(frame_length).fields

    def unpack(self, buf: bytes | bytearray | memoryview, offset: int, frame_length: int) -> list:
        """Raw wire values scaled to the declared units, for a frame of ``frame_length``."""
        plan = self._plan(frame_length)
        values = list(plan.struct.unpack_from(buf, offset))
        for i, scale in plan.multiplied:
            values[i] *= scale
        for i, divisor in plan.divided:
            values[i] /= divisor
        return values

    def build(self, buf: bytes | bytearray | memoryview, offset: int, frame_length: int) -> Any:
        """``cls(*self.unpack(buf, offset, frame_length))``, the same object, built faster.

        A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``, which
        looks the attribute up by name every time: for the 41 fields of a navigation frame that
        was the largest cost of decoding it. Each frame length has a builder generated from the
        declaration instead (see ``_builder``). Classes it does not apply to are built by
        ``__init__``.
        """
        build = self._builders.get(frame_length)
        if build is None:
            build = self._plan(frame_length).build
        return build(buf, offset)

    def builder(self, frame_length: int) -> Callable[[Any, int], Any]:
        """``build`` for frames of ``frame_length``: ``(buf, offset) -> instance``."""
        return self._plan(frame_length).build

    def pack(self, obj: Any, frame_length: int) -> bytes:
        """The payload bytes of ``obj`` (a declared dataclass) for a frame of ``frame_length``.

        Values are converted back from the declared unit (rounded for integer types); the
        simulator and the tests use this, the bridge itself never encodes navigation frames.
        """
        plan = self._plan(frame_length)
        raw: list[Any] = []
        for f in plan.fields:
            value = getattr(obj, f.name)
            code = f.spec.struct_code
            if code.endswith("s"):
                raw.append(bytes(value))
            elif code == "f":
                raw.append(float(value) / f.spec.scale)
            else:
                divisor = f.spec.divisor
                raw.append(round(value * divisor if divisor else value / f.spec.scale))
        return plan.struct.pack(*raw)

    def _plan(self, frame_length: int) -> _Plan:
        plan = self._plans.get(frame_length)
        if plan is None:
            present = tuple(f for f in self.fields if f.spec.since <= frame_length)
            plan = _Plan(present)
            plan.build = _builder(self.cls, plan) or _by_init(self.cls, self, frame_length)
            self._plans[frame_length] = plan
            self._builders[frame_length] = plan.build
        return plan

    def doc_table(self) -> str:
        """The layout as a Markdown table, for the docs."""
        rows = [
            "| offset | field | type | unit | scale | since N | meaning |",
            "|---|---|---|---|---|---|---|",
        ]
        for f in self.fields:
            s = f.spec
            since = str(s.since) if s.since else ""
            scale = "" if s.scale == 1.0 else f"{s.scale:.9g}"
            rows.append(
                f"| {f.offset} | {f.name} | {s.wire} | {s.unit} | {scale} | {since} | {s.doc} |"
            )
        return "\n".join(rows)


def _by_init(cls: type, layout: Layout, frame_length: int) -> Callable[[Any, int], Any]:
    """The builder of a class ``_builder`` does not apply to: its own ``__init__``."""

    def build(buf: Any, offset: int) -> Any:
        return cls(*layout.unpack(buf, offset, frame_length))

    return build


def _builder(cls: type, plan: _Plan) -> Callable[[Any, int], Any] | None:
    """A function ``(buf, offset) -> cls instance`` for ``plan``, generated from the declaration;
    None when ``cls`` must be built by its ``__init__``.

    The generated code unpacks the payload, scales each field with its declared scale as a
    constant, and stores every slot with a plain attribute assignment, the fastest store Python
    has. That needs a class whose ``__setattr__`` is object's, which a frozen dataclass is not:
    the instance is made as a twin class with the very same slots, filled in, then given its
    real class (``__class__`` assignment, which Python allows between identical layouts). Each
    value is the one ``unpack`` gives, and fields a frame is too short for get their defaults.
    """
    if not dataclasses.is_dataclass(cls) or hasattr(cls, "__post_init__"):
        return None
    slots = getattr(cls, "__slots__", ())
    fields = dataclasses.fields(cls)
    if cls.__bases__ != (object,) or set(slots) != {f.name for f in fields}:
        return None
    present = {f.name for f in plan.fields}
    if any(f.name not in present and f.default is dataclasses.MISSING for f in fields):
        return None  # a field without a value: let __init__ say so
    twin = type(f"_{cls.__name__}Slots", (), {"__slots__": tuple(slots)})
    try:
        _new(twin).__class__ = cls
    except TypeError:
        return None
    factors = (*plan.multiplied, *plan.divided)
    if not all(isinstance(x, float) and math.isfinite(x) for _, x in factors):
        return None  # written into the code as literals, which only finite floats have
    scaled = {i: f"* {scale!r}" for i, scale in plan.multiplied}
    scaled.update({i: f"/ {divisor!r}" for i, divisor in plan.divided})
    names = [f"v{i}" for i in range(len(plan.fields))]
    namespace: dict[str, Any] = {
        "new": _new,
        "twin": twin,
        "cls": cls,
        "unpack": plan.struct.unpack_from,
    }
    lines = [
        "def build(buf, offset):",
        f"    ({', '.join(names)},) = unpack(buf, offset)",
        "    obj = new(twin)",
    ]
    for i, f in enumerate(plan.fields):
        lines.append(f"    obj.{f.name} = {names[i]} {scaled.get(i, '')}".rstrip())
    for f in fields:
        if f.name not in present:
            namespace[f"default_{f.name}"] = f.default
            lines.append(f"    obj.{f.name} = default_{f.name}")
    lines += ["    obj.__class__ = cls", "    return obj"]
    exec("\n".join(lines), namespace)  # source generated from the declaration alone
    build: Callable[[Any, int], Any] = namespace["build"]
    build.__qualname__ = build.__name__ = f"generated_build_{cls.__name__}"
    return build


_new = object.__new__


class _Plan:
    """Precomputed decoding for one frame length: the fields present and their struct."""

    __slots__ = ("build", "divided", "fields", "multiplied", "size", "struct")

    def __init__(self, fields: Sequence[LayoutField]) -> None:
        self.fields = tuple(fields)
        self.struct = struct.Struct("<" + "".join(f.spec.struct_code for f in fields))
        self.size = self.struct.size
        multiplied: list[tuple[int, float]] = []
        divided: list[tuple[int, float]] = []
        for i, f in enumerate(fields):
            if f.spec.scale == 1.0:
                continue
            divisor = f.spec.divisor
            if divisor is not None:
                divided.append((i, divisor))
            else:
                multiplied.append((i, f.spec.scale))
        self.multiplied = tuple(multiplied)
        self.divided = tuple(divided)
        self.build: Callable[[Any, int], Any] = _new  # set by Layout._plan


def main() -> None:
    from navbridge.nav.frames import COMPASS_LAYOUT, NAV_LAYOUT

    print("## 0xD1 navigation frame payload\n")
    print(NAV_LAYOUT.doc_table())
    print("\n## 0xA1 compass calibration status: three of these structs\n")
    print(COMPASS_LAYOUT.doc_table())


if __name__ == "__main__":
    main()
