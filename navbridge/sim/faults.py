"""What can go wrong on a simulated device and its line, and the ``--fault`` syntax for it.

``--fault`` takes one ``NAME[=VALUE]`` each time and may be repeated:

====================  ==========================================================================
``noise=P[:MAX]``     with probability P before each frame, 1 to MAX (default 16) random bytes
``checksum=P``        with probability P a frame has one payload byte corrupted (bad checksum)
``false-header=P``    with probability P a frame is preceded by ``EB 90 N D1``, a false header
                      whose extent covers the real frame
``truncate=P``        with probability P only the first part of a frame is sent
``gps-loss=A:B``      from A to B seconds of simulator time: no fix, 0 satellites (repeatable)
``sensor=S[:A:B]``    sensor S (compass, gyro, accel, baro) reports a fault, always or from A to
                      B seconds (repeatable); a redundant unit switches to its spare IMU
``compass-cal``       the compass needs calibration (state bit 3) until a calibration succeeds
                      and is accepted
``magcal-fail=PCT``   compass calibrations fail (status 5) on reaching PCT percent
====================  ==========================================================================

For example ``--fault noise=0.05 --fault checksum=0.01 --fault gps-loss=20:30 --fault
sensor=gyro --fault magcal-fail=60``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

from navbridge.nav.names import FAULTS

SENSOR_BITS = {fault.sensor: fault.bit for fault in FAULTS}


@dataclass(frozen=True, slots=True)
class SensorFault:
    """Sensor ``sensor`` (a key of SENSOR_BITS) reports a fault from ``start`` to ``end`` s."""

    sensor: str
    start: float = 0.0
    end: float = math.inf

    def __post_init__(self) -> None:
        if self.sensor not in SENSOR_BITS:
            raise ValueError(f"unknown sensor {self.sensor!r}; one of {', '.join(SENSOR_BITS)}")

    @property
    def bit(self) -> int:
        return SENSOR_BITS[self.sensor]

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


@dataclass(frozen=True, slots=True)
class FaultConfig:
    """The faults a simulated device injects; the default injects none."""

    noise_probability: float = 0.0
    noise_bytes: int = 16  # a noise burst is 1 to this many random bytes
    bad_checksum_probability: float = 0.0
    false_header_probability: float = 0.0
    truncate_probability: float = 0.0
    gps_loss: tuple[tuple[float, float], ...] = ()  # (start, end) windows of simulator time
    sensor_faults: tuple[SensorFault, ...] = ()
    compass_needs_cal: bool = False
    magcal_fail_pct: int | None = None

    def __post_init__(self) -> None:
        for name in (
            "noise_probability",
            "bad_checksum_probability",
            "false_header_probability",
            "truncate_probability",
        ):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be 0..1, not {p}")
        if self.noise_bytes < 1:
            raise ValueError("noise_bytes must be at least 1")
        for start, end in self.gps_loss:
            if not start < end:
                raise ValueError(f"GPS loss window {start}:{end} does not end after it starts")
        if self.magcal_fail_pct is not None and not 0 <= self.magcal_fail_pct < 100:
            raise ValueError(f"magcal_fail_pct must be 0..99, not {self.magcal_fail_pct}")

    def gps_lost(self, t: float) -> float | None:
        """The start of the GPS-loss window ``t`` falls in, or None."""
        for start, end in self.gps_loss:
            if start <= t < end:
                return start
        return None

    def sensor_bits(self, t: float) -> int:
        bits = 0
        for fault in self.sensor_faults:
            if fault.active(t):
                bits |= fault.bit
        return bits


def _probability(text: str) -> float:
    p = float(text)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"probability {text} is not 0..1")
    return p


def _window(text: str) -> tuple[float, float]:
    start, sep, end = text.partition(":")
    if not sep:
        raise ValueError(f"{text!r} is not START:END in seconds")
    return float(start), float(end)


def parse_fault(text: str, into: FaultConfig | None = None) -> FaultConfig:
    """``into`` (default: no faults) with the one ``--fault`` option ``text`` added.

    Raises ValueError with a one-line message naming the option.
    """
    config = into or FaultConfig()
    name, _, value = text.strip().partition("=")
    try:
        if name == "noise":
            p, _, most = value.partition(":")
            return replace(
                config,
                noise_probability=_probability(p),
                noise_bytes=int(most) if most else config.noise_bytes,
            )
        if name == "checksum":
            return replace(config, bad_checksum_probability=_probability(value))
        if name == "false-header":
            return replace(config, false_header_probability=_probability(value))
        if name == "truncate":
            return replace(config, truncate_probability=_probability(value))
        if name == "gps-loss":
            return replace(config, gps_loss=(*config.gps_loss, _window(value)))
        if name == "sensor":
            sensor, sep, window = value.partition(":")
            fault = SensorFault(sensor, *_window(window)) if sep else SensorFault(sensor)
            return replace(config, sensor_faults=(*config.sensor_faults, fault))
        if name == "compass-cal":
            return replace(config, compass_needs_cal=value.lower() not in ("0", "no", "false"))
        if name == "magcal-fail":
            return replace(config, magcal_fail_pct=int(value))
    except ValueError as e:
        raise ValueError(f"--fault {text}: {e}") from None
    raise ValueError(
        f"--fault {text}: unknown fault {name!r}; one of noise, checksum, false-header, "
        "truncate, gps-loss, sensor, compass-cal, magcal-fail"
    )


def parse_faults(texts: Iterable[str]) -> FaultConfig:
    """The FaultConfig of a list of ``--fault`` options (see the module docstring)."""
    config = FaultConfig()
    for text in texts:
        config = parse_fault(text, config)
    return config
