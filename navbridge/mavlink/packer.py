"""MAVLink 2 packing, byte for byte what pymavlink's ``msg.pack(mav)`` produces, at a fraction
of its cost. No I/O.

pymavlink's ``pack`` builds a header object, a bytearray it copies three times, a CRC object and
three ``struct.pack`` calls per message. This packer precompiles, once per message class and from
pymavlink's own metadata, what it needs: the class's payload ``struct.Struct`` (its
``unpacker``, the very struct pymavlink packs with), a getter of the fields in wire order, the
message id and its ``crc_extra``. Per message it then packs the payload, drops its trailing zero
bytes (MAVLink 2 truncation: pymavlink keeps at least one byte), packs the header with the
packer's ``seq``, ``srcSystem`` and ``srcComponent`` exactly as pymavlink reads them (pymavlink's
``pack`` does not advance ``seq``; ``MAVLink.send`` would), and adds the X.25 (MCRF4XX) checksum
over header, payload and ``crc_extra``, computed by fastcrc, the C implementation pymavlink
itself uses. ``pack_all`` packs a batch the way ``MAVLink.send`` numbers it, one ``seq`` each,
in one loop: the bridge's per-frame path.

Falls back to pymavlink's own ``pack`` whenever the shortcut could differ: when the packer signs
(``mav.signing.sign_outgoing``: signatures, timestamps and link ids stay pymavlink's business),
when fastcrc is not there, and for a class whose struct format this module does not read.

Unlike pymavlink's ``pack``, this one leaves the message untouched (pymavlink stores the header,
payload, CRC and bytes it made on the message); nothing in the bridge reads those back from a
message it sent. ``tests/test_packer.py`` proves the bytes equal over every message of the dialect.
"""

from __future__ import annotations

import inspect
import re
import struct
from collections.abc import Callable
from operator import attrgetter, itemgetter
from typing import Any

from navbridge.mavlink.dialect import MAVLinkMessage, Message, mavlink

_crc: Callable[[Any, int], int] | None = getattr(mavlink, "mcrf4xx", None)

# After the 0xFD magic: len, incompat_flags, compat_flags, seq, sysid, compid, msgid (24 bits,
# little-endian). The magic is left out because the checksum starts after it.
_HEADER = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
_MAGIC_V2 = b"\xfd"
_TOKEN = re.compile(r"(\d*)([a-zA-Z?])")


class _Plan:
    """What packing one message class needs, computed once."""

    __slots__ = (
        "arity",
        "defaults",
        "extra",
        "fields_order",
        "id_hi",
        "id_lo",
        "pack_fields",
        "pack_payload",
        "values",
    )

    def __init__(
        self,
        cls: type[MAVLinkMessage],
        values: Callable[[Any], tuple[Any, ...]],
        wire_order: Callable[[tuple[Any, ...]], tuple[Any, ...]] | None = None,
        in_wire_order: bool = False,
    ) -> None:
        self.pack_payload = cls.unpacker.pack
        self.values = values  # a message's field values in wire order
        # Fields' values (argument order) to wire order; None when they are in it already.
        self.fields_order: Callable[[tuple[Any, ...]], tuple[Any, ...]] | None = (
            None if in_wire_order else wire_order
        )
        # Whether Fields' values are packed as they are (not for a class with arrays or chars).
        self.pack_fields = in_wire_order or wire_order is not None
        # The arguments' defaults (extension fields have them), for Fields that leave them out.
        parameters = list(inspect.signature(cls.__init__).parameters.values())[1:]
        self.defaults = tuple(p.default for p in parameters)
        self.arity = len(self.defaults)
        self.extra = bytes((cls.crc_extra,))
        self.id_lo = cls.id & 0xFFFF
        self.id_hi = cls.id >> 16


def _plan(cls: type[MAVLinkMessage]) -> _Plan | None:
    """The plan of ``cls``, or None when its format is not one this module reads."""
    fmt = cls.unpacker.format
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if not fmt.startswith("<"):
        return None
    tokens = _TOKEN.findall(fmt[1:])
    names = list(cls.ordered_fieldnames)
    if "".join(n + c for n, c in tokens) != fmt[1:] or len(tokens) != len(names):
        return None
    # A field is one struct item, except arrays of numbers, whose elements are items each, as
    # pymavlink's generated pack passes them (self.q[0], self.q[1], ...). A char array is one
    # 's' item, which pymavlink packs from the bytes it was given (``_<name>_raw``; the
    # attribute itself is the decoded text).
    arrays = {
        name: int(count)
        for (count, code), name in zip(tokens, names, strict=True)
        if count and code != "s"
    }
    chars = {name for (_, code), name in zip(tokens, names, strict=True) if code == "s"}
    if not arrays and not chars:
        if len(names) == 1:
            single = attrgetter(names[0])
            return _Plan(cls, lambda msg: (single(msg),), in_wire_order=True)
        positions = [cls.fieldnames.index(name) for name in names]
        in_order = positions == list(range(len(names)))
        return _Plan(cls, attrgetter(*names), itemgetter(*positions), in_order)

    def values(msg: Any) -> tuple[Any, ...]:
        out: list[Any] = []
        for name in names:
            if name in chars:
                raw = getattr(msg, f"_{name}_raw", None)
                out.append(getattr(msg, name) if raw is None else raw)
                continue
            value = getattr(msg, name)
            count = arrays.get(name)
            if count is None:
                out.append(value)
            else:
                out.extend(value[i] for i in range(count))
        return tuple(out)

    return _Plan(cls, values)


# What a value no field can hold raises in struct.pack (pymavlink's as well as ours).
PACK_ERRORS = (struct.error, OverflowError, ValueError)


def _reraise(cls: type[MAVLinkMessage], exc: Exception) -> None:
    raise exc


class Packer:
    """Packs messages as ``mav`` (a pymavlink ``MAVLink``) would; see the module docstring."""

    def __init__(self, mav: mavlink.MAVLink) -> None:
        self.mav = mav
        self._plans: dict[type, _Plan | None] = {}
        # Packets made by pack_all, by class (the Core's counts of messages sent, by name), and
        # the messages it left out because a value did not fit.
        self.sent: dict[type[MAVLinkMessage], int] = {}
        self.failed = 0

    def pack(self, msg: Message) -> bytes:
        """``msg.pack(mav)``'s bytes; ``seq`` stays where it is, as pymavlink's pack leaves it."""
        mav = self.mav
        seq = mav.seq
        sent, failed = dict(self.sent), self.failed
        try:
            packets, _ = self.pack_all([msg], _reraise)
        finally:
            mav.seq = seq
            self.sent, self.failed = sent, failed  # not sent: not counted
        return packets[0]

    def _pymavlink(self, msg: Message, seq: int) -> bytes:
        """pymavlink's own pack of ``msg``, numbered ``seq``."""
        if isinstance(msg, tuple):
            msg = msg[0](*msg[1])
        self.mav.seq = seq
        return msg.pack(self.mav)

    def pack_all(
        self,
        messages: list[Message],
        failed: Callable[[type[MAVLinkMessage], Exception], None],
    ) -> tuple[list[bytes], list[type[MAVLinkMessage]]]:
        """Each message (a pymavlink message or :data:`Fields`) packed with the next ``seq``,
        which advances by one per packet, as pymavlink's ``send`` numbers them: (the packets,
        the class of each). A message with a value its field cannot hold (PACK_ERRORS) is
        handed to ``failed`` (its class, the error), takes no ``seq``, is left out and counted
        in :attr:`failed`. Each packet is counted in :attr:`sent`, by class.
        """
        mav = self.mav
        crc = _crc
        shortcut = not mav.signing.sign_outgoing
        plans = self._plans
        counts = self.sent
        seq = mav.seq
        system = mav.srcSystem
        component = mav.srcComponent
        pack_header = _HEADER.pack
        packets: list[bytes] = []
        classes: list[type[MAVLinkMessage]] = []
        try:
            for msg in messages:
                if msg.__class__ is tuple:  # Fields
                    cls, values = msg
                else:
                    cls = type(msg)
                    values = None
                try:
                    plan = plans[cls]
                except KeyError:
                    plan = plans[cls] = _plan(cls)
                try:
                    if plan is None or crc is None or not shortcut:
                        packet = self._pymavlink(msg, seq)
                    else:
                        if values is None:
                            payload = plan.pack_payload(*plan.values(msg))
                        elif plan.pack_fields:
                            if len(values) < plan.arity:
                                values += plan.defaults[len(values) :]
                            order = plan.fields_order
                            if order is not None:
                                values = order(values)
                            payload = plan.pack_payload(*values)
                        else:  # Fields of a class with arrays or chars: the message, built
                            payload = plan.pack_payload(*plan.values(cls(*values)))
                        # MAVLink 2 drops trailing zeros; pymavlink keeps at least one byte.
                        body = payload.rstrip(b"\0") or payload[:1]
                        tail = pack_header(
                            len(body), 0, 0, seq, system, component, plan.id_lo, plan.id_hi
                        )
                        tail += body
                        # The checksum covers header and payload, then crc_extra.
                        packet = _MAGIC_V2 + tail + _CRC.pack(crc(plan.extra, crc(tail, 0xFFFF)))
                except PACK_ERRORS as exc:
                    self.failed += 1
                    failed(cls, exc)
                    continue
                seq = (seq + 1) & 0xFF
                packets.append(packet)
                classes.append(cls)
                counts[cls] = counts.get(cls, 0) + 1
        finally:
            mav.seq = seq  # also for the packets made before an error
        return packets, classes


# The most bytes of MAVLink put in one UDP datagram. mavlink-router reads a datagram into a
# buffer of 4 × 280 bytes (4 × MAVLINK_MAX_PACKET_LEN) and loses what does not fit; 1024 also
# stays far below any link's MTU, so no datagram is ever fragmented.
DATAGRAM_LIMIT = 1024


def datagrams(packets: list[bytes], limit: int = DATAGRAM_LIMIT) -> list[bytes]:
    """``packets`` (whole MAVLink packets, in order) joined into as few datagrams as ``limit``
    allows; a packet is never split. Receivers parse a datagram as a byte stream: pymavlink
    (MAVProxy), QGroundControl, mavlink-router and ArduPilot take every packet in it."""
    if len(packets) <= 1:
        return packets
    if sum(map(len, packets)) <= limit:
        return [b"".join(packets)]
    out: list[bytes] = []
    group: list[bytes] = []
    size = 0
    for packet in packets:
        if group and size + len(packet) > limit:
            out.append(b"".join(group))
            group = []
            size = 0
        group.append(packet)
        size += len(packet)
    if group:
        out.append(b"".join(group))
    return out
