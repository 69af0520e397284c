"""What the device's state byte, redundancy byte, fix and attitude base say to MAVLink:
HEARTBEAT's system_status, SYS_STATUS's sensor health, and the STATUSTEXTs their changes cause
(docs/mavlink-mapping.md, "Out, at 1 Hz" and "STATUSTEXT, the link and silence"). The changes
are found by core/device_watch.py, which calls these with each. The state and redundancy bytes'
STATUSTEXTs are the journal's too: each goes with a DeviceNews of the same text."""

from __future__ import annotations

from navbridge.core.position import FIX_FOR_POSITION
from navbridge.core.state import DeviceNews
from navbridge.core.vertical import (
    ATTITUDE_BASE_PRIMARY,
    ATTITUDE_BASE_VERTICAL,
    TEXT_NO_VERTICAL,
    TEXT_VERTICAL,
)
from navbridge.mavlink.dialect import MAVLinkMessage
from navbridge.mavlink.dialect import mavlink as _ml
from navbridge.mavlink.statustext import CRITICAL, INFO, NOTICE, WARNING, statustext
from navbridge.nav.names import (
    FAULTS,
    FIX_BY_STATUS,
    REDUNDANCY,
    STATE_ACCEL_FAULT,
    STATE_AHRS_MASK,
    STATE_BARO_FAULT,
    STATE_COMPASS_FAULT,
    STATE_COMPASS_NEEDS_CAL,
    STATE_GYRO_FAULT,
    AhrsState,
)

_SENSOR_GYRO = _ml.MAV_SYS_STATUS_SENSOR_3D_GYRO
_SENSOR_ACCEL = _ml.MAV_SYS_STATUS_SENSOR_3D_ACCEL
_SENSOR_MAG = _ml.MAV_SYS_STATUS_SENSOR_3D_MAG
_SENSOR_BARO = _ml.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
_SENSOR_GPS = _ml.MAV_SYS_STATUS_SENSOR_GPS
_SENSOR_AHRS = _ml.MAV_SYS_STATUS_AHRS


def ahrs_class(state: int) -> int:
    """The AHRS state bits, undocumented values (3..7) counting as an error."""
    ahrs = state & STATE_AHRS_MASK
    return ahrs if ahrs <= AhrsState.NORMAL else AhrsState.ERROR


def system_status(state: int) -> int:
    """HEARTBEAT.system_status of a device that is talking, by its state byte."""
    ahrs = ahrs_class(state)
    if ahrs == AhrsState.INITIALISING:
        return _ml.MAV_STATE_BOOT
    if ahrs == AhrsState.NORMAL:
        return _ml.MAV_STATE_ACTIVE
    return _ml.MAV_STATE_CRITICAL


def sensor_health(state: int, gps_healthy: bool) -> int:
    """SYS_STATUS's healthy sensors of a device that is talking."""
    health = 0
    if not state & STATE_GYRO_FAULT:
        health |= _SENSOR_GYRO
    if not state & STATE_ACCEL_FAULT:
        health |= _SENSOR_ACCEL
    if not state & (STATE_COMPASS_FAULT | STATE_COMPASS_NEEDS_CAL):
        health |= _SENSOR_MAG
    if not state & STATE_BARO_FAULT:
        health |= _SENSOR_BARO
    if gps_healthy:
        health |= _SENSOR_GPS
    if ahrs_class(state) == AhrsState.NORMAL:
        health |= _SENSOR_AHRS
    return health


def _tell(text: str, severity: int, out: list[MAVLinkMessage], news: list[object]) -> None:
    out.append(statustext(f"NAV: {text}", severity))
    news.append(DeviceNews(text, severity))


def state_news(
    previous: int | None, state: int, out: list[MAVLinkMessage], news: list[object]
) -> bool:
    """The STATUSTEXTs (and DeviceNews) of a new state byte (``previous`` None: the first
    frame's); True when the AHRS is re-initialising."""
    # Problems present in the first frame are news, so the baseline is "no problems".
    changed = (previous or 0) ^ state
    if changed & STATE_COMPASS_NEEDS_CAL:
        if state & STATE_COMPASS_NEEDS_CAL:
            _tell("compass needs calibration", WARNING, out, news)
        else:
            _tell("compass calibration OK", INFO, out, news)
    for fault in FAULTS:
        if changed & fault.bit:
            if state & fault.bit:
                _tell(f"{fault.label} fault", CRITICAL, out, news)
            else:
                _tell(f"{fault.label} fault cleared", NOTICE, out, news)
    ahrs = ahrs_class(state)
    before = None if previous is None else ahrs_class(previous)
    if ahrs == before:
        return False
    if ahrs == AhrsState.ERROR:
        _tell("AHRS error", CRITICAL, out, news)
    elif before is None:
        pass  # initialising or normal at start: nothing to report
    elif ahrs == AhrsState.NORMAL:
        if before == AhrsState.ERROR:
            _tell("AHRS normal", NOTICE, out, news)
        else:
            _tell("AHRS ready", INFO, out, news)
    else:
        _tell("AHRS re-initialising", WARNING, out, news)
        return True
    return False


def redundancy_news(
    previous: int | None, redundancy: int, out: list[MAVLinkMessage], news: list[object]
) -> None:
    """The STATUSTEXTs (and DeviceNews) of a new redundancy byte; the first frame's
    (``previous`` None) is the baseline."""
    if previous is None:
        return
    for selection in REDUNDANCY:
        value = selection.value(redundancy)
        if value != selection.value(previous):
            source = selection.source(redundancy)
            name = f"source {value}" if source is None else source.label
            _tell(f"{selection.label} now {name}", NOTICE, out, news)


def fix_news(previous: int, fix: int, out: list[MAVLinkMessage]) -> None:
    """The STATUSTEXT of a change of fix (gps_status) that gains or loses a position."""
    has_fix = fix >= FIX_FOR_POSITION
    if has_fix == (previous >= FIX_FOR_POSITION):
        return
    if has_fix:
        out.append(statustext(f"NAV: GPS {FIX_BY_STATUS[fix].kind} fix", INFO))
    else:
        out.append(statustext("NAV: GPS fix lost", WARNING))


def attitude_news(
    before: str | None, before_wanted: str | None, base: str, wanted: str, out: list[MAVLinkMessage]
) -> None:
    """The STATUSTEXT of a change of the base ATTITUDE reports (core/vertical.py) or of the one
    asked for (``before_wanted`` None: a new choice, announced afresh): the frames carry no
    vertical attitude although it is asked for, or they carry it again."""
    if base != wanted:
        out.append(statustext(TEXT_NO_VERTICAL, WARNING))
    elif (
        base == ATTITUDE_BASE_VERTICAL
        and before == ATTITUDE_BASE_PRIMARY
        and before_wanted == ATTITUDE_BASE_VERTICAL
    ):
        out.append(statustext(TEXT_VERTICAL, NOTICE))
