"""The MAVLink parameter protocol over the bridge's runtime settings. No I/O.

Ground stations read every parameter while connecting (QGroundControl's connection does not
complete until it has all ``param_count`` of them) and may change them: PARAM_SET changes the
setting live and the answer is a PARAM_VALUE with the value now in force. A value that is out of
range, not finite, or for a read-only parameter leaves the setting as it was, and the PARAM_VALUE
says so by carrying the unchanged value. Changes last until the daemon restarts: the
configuration file stays the source of the settings at start.

Values travel in the float ``param_value``. REAL32 parameters are the float itself; INT32 ones
use the bytewise encoding (the int32's four bytes reinterpreted as a float), which is what
AUTOPILOT_VERSION announces (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) and what
QGroundControl and MAVProxy decode for an autopilot that is not ArduPilot.

The set (``bridge_params``), in index order:

- ``RATE_*`` (REAL32, Hz): each message's rate, as [mavlink.rates]; 0 = off, -1 = with every
  device frame. RATE_HEARTBEAT cannot be turned off (routers forget a silent component).
- ``SYSID_THISMAV``, ``SYSID_COMPID``, ``SYSID_MAV_TYPE`` (INT32, read-only): the identity.
  Changing it under a connected ground station would make it lose the vehicle; it comes from
  the configuration.
- ``DEV_DUAL_ANTENNA`` (INT32 0/1), ``DEV_SILENT_TMO`` (REAL32, s), ``DEV_ATT_BASE`` (INT32,
  0 primary, 1 vertical: ``attitude_base``): [device].
- ``CAL_POLL_RATE`` (REAL32, Hz), ``CAL_TIMEOUT`` (REAL32, s): [magcal].
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from navbridge.mavlink.dialect import MAVLinkMessage, mavlink
from navbridge.mavlink.identity import Identity
from navbridge.mavlink.magcal import MagCalMachine
from navbridge.mavlink.translate import ATTITUDE_BASES, MAX_RATE_HZ, Translator

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32

NAME_MAX = 16  # PARAM_VALUE.param_id is char[16]
EVERY_FRAME = -1.0  # a rate parameter's value for "with every frame" (math.inf inside)

_INT32 = struct.Struct("<i")
_FLOAT = struct.Struct("<f")


def encode_value(kind: int, value: float) -> float:
    """``value`` as it travels in param_value."""
    if kind == INT32:
        return _FLOAT.unpack(_INT32.pack(int(value)))[0]
    return float(value)


def decode_value(kind: int, wire: float) -> float:
    """The value a param_value carries for a parameter of ``kind``."""
    if kind == INT32:
        return float(_INT32.unpack(_FLOAT.pack(wire))[0])
    return _FLOAT.unpack(_FLOAT.pack(wire))[0]  # a float32 as it arrived


@dataclass(frozen=True, slots=True)
class Param:
    name: str
    kind: int  # REAL32 or INT32
    get: Callable[[], float]
    set: Callable[[float], None] | None = None  # None: read-only
    low: float = -math.inf
    high: float = math.inf

    def accepts(self, value: float) -> bool:
        return self.set is not None and math.isfinite(value) and self.low <= value <= self.high


@dataclass(slots=True)
class ParamStats:
    sets: int = 0  # changed a setting
    refused: int = 0  # read-only, out of range, or not finite
    unknown: int = 0  # a name or index we do not have


class ParamSet:
    """An ordered, fixed set of parameters and the protocol's answers over it."""

    def __init__(self, params: Iterable[Param]) -> None:
        self._params = list(params)
        self._by_name: dict[str, int] = {}
        for index, p in enumerate(self._params):
            if not 0 < len(p.name) <= NAME_MAX or not p.name.isascii():
                raise ValueError(f"parameter name {p.name!r}: 1..16 ASCII characters")
            if p.name in self._by_name:
                raise ValueError(f"parameter {p.name} twice")
            self._by_name[p.name] = index
        self.stats = ParamStats()

    def __len__(self) -> int:
        return len(self._params)

    @property
    def names(self) -> list[str]:
        return [p.name for p in self._params]

    def get(self, name: str) -> float:
        return self._params[self._by_name[name]].get()

    def value_message(self, index: int) -> MAVLinkMessage:
        p = self._params[index]
        return mavlink.MAVLink_param_value_message(
            p.name.encode("ascii"),
            encode_value(p.kind, p.get()),
            p.kind,
            len(self._params),
            index,
        )

    def request_list(self) -> list[MAVLinkMessage]:
        """PARAM_REQUEST_LIST: every parameter, in index order."""
        return [self.value_message(i) for i in range(len(self._params))]

    def _index(self, param_id: str, param_index: int) -> int | None:
        if param_index >= 0:  # -1: by name
            return param_index if param_index < len(self._params) else None
        return self._by_name.get(param_id)

    def request_read(self, param_id: str, param_index: int) -> list[MAVLinkMessage]:
        """PARAM_REQUEST_READ: the one parameter, or nothing for one we do not have."""
        index = self._index(param_id, param_index)
        if index is None:
            self.stats.unknown += 1
            return []
        return [self.value_message(index)]

    def set(self, param_id: str, wire_value: float) -> list[MAVLinkMessage]:
        """PARAM_SET: the PARAM_VALUE with the value in force afterwards (nothing if unknown)."""
        index = self._by_name.get(param_id)
        if index is None:
            self.stats.unknown += 1
            return []
        p = self._params[index]
        value = decode_value(p.kind, wire_value)
        if p.accepts(value):
            assert p.set is not None
            p.set(value)
            self.stats.sets += 1
        else:
            self.stats.refused += 1
        return [self.value_message(index)]


# ---------------------------------------------------------------------------------------------
# The bridge's parameters

# (parameter name, rate name): the order is the index order ground stations see.
RATE_PARAMS = (
    ("RATE_ATTITUDE", "attitude"),
    ("RATE_GLOBAL_POS", "global_position_int"),
    ("RATE_VFR_HUD", "vfr_hud"),
    ("RATE_GPS_RAW", "gps_raw_int"),
    ("RATE_ALTITUDE", "altitude"),
    ("RATE_ATT_QUAT", "attitude_quaternion"),
    ("RATE_AHRS2", "ahrs2"),
    ("RATE_PRESSURE", "scaled_pressure"),
    ("RATE_HEARTBEAT", "heartbeat"),
    ("RATE_SYS_STATUS", "sys_status"),
    ("RATE_SYSTEM_TIME", "system_time"),
    ("RATE_GPS_INPUT", "gps_input"),
)
RATE_MAX = MAX_RATE_HZ  # Hz: faster than any device frame rate, so the same as every frame
HEARTBEAT_MIN = 0.2  # Hz


def _rate_param(name: str, rate: str, translator: Translator) -> Param:
    def get() -> float:
        hz = translator.rate(rate)
        return EVERY_FRAME if math.isinf(hz) else hz

    def set_(value: float) -> None:
        translator.set_rate(rate, math.inf if value == EVERY_FRAME else value)

    if rate == "heartbeat":
        return Param(name, REAL32, get, set_, HEARTBEAT_MIN, RATE_MAX)
    return _RateParam(name, REAL32, get, set_, 0.0, RATE_MAX)


@dataclass(frozen=True, slots=True)
class _RateParam(Param):
    def accepts(self, value: float) -> bool:
        # -1 (every frame) is the one value below the range that is allowed.
        return value == EVERY_FRAME or Param.accepts(self, value)


def bridge_params(
    translator: Translator, magcal: MagCalMachine, identity: Identity, gps_input: bool
) -> ParamSet:
    """The parameter set over the live objects; RATE_GPS_INPUT only when GPS_INPUT is on."""
    params = [
        _rate_param(name, rate, translator)
        for name, rate in RATE_PARAMS
        if rate != "gps_input" or gps_input
    ]

    def set_dual(v: float) -> None:
        translator.dual_antenna = bool(v)

    def set_silent(v: float) -> None:
        translator.silent_timeout = v

    def set_base(v: float) -> None:
        translator.attitude_base = ATTITUDE_BASES[int(v)]

    def set_poll(v: float) -> None:
        magcal.poll_rate = v

    def set_timeout(v: float) -> None:
        magcal.timeout = v

    params += [
        Param("SYSID_THISMAV", INT32, lambda: identity.system_id),
        Param("SYSID_COMPID", INT32, lambda: identity.component_id),
        Param("SYSID_MAV_TYPE", INT32, lambda: identity.mav_type),
        Param("DEV_DUAL_ANTENNA", INT32, lambda: int(translator.dual_antenna), set_dual, 0, 1),
        Param("DEV_SILENT_TMO", REAL32, lambda: translator.silent_timeout, set_silent, 0.1, 60),
        Param(
            "DEV_ATT_BASE",
            INT32,
            lambda: ATTITUDE_BASES.index(translator.attitude_base),
            set_base,
            0,
            len(ATTITUDE_BASES) - 1,
        ),
        Param("CAL_POLL_RATE", REAL32, lambda: magcal.poll_rate, set_poll, 0.1, 50),
        Param("CAL_TIMEOUT", REAL32, lambda: magcal.timeout, set_timeout, 0.5, 3600),
    ]
    return ParamSet(params)
