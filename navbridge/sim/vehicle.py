"""A vehicle flying a circle, as a pure function of time.

The vehicle flies a horizontal circle around ``origin`` at constant ground speed while its height
follows a slow sine. Every quantity is the exact derivative of the one it comes from (position,
velocity, acceleration; attitude and its rates), so tests can check the frames for physical
consistency, not only for plausible numbers.

Conventions, as the device reports them:

- NED: north, east, down; ``velocity_d`` and ``accel_d`` are positive downwards.
- Yaw is the track (a coordinated turn with no wind: the nose points along the velocity), north 0,
  east +pi/2, in -pi..pi. Roll is the coordinated-turn bank ``atan(v^2 / (r g))``, right wing down
  positive, so a clockwise circle banks right. Pitch is the flight-path angle ``atan(climb / v)``.
- The rates are the time derivatives of the Euler angles (``yaw_rate = v / r`` in a steady turn),
  which is what the frame's "clockwise positive" yaw rate describes. A body-mounted gyro would see
  them mixed by the bank angle; the difference is below the device's own noise at these angles.
- Acceleration includes gravity, as an accelerometer sees it: it is the specific force rotated to
  NED, so a vehicle at rest reads ``accel_d = -g``. The firmware is ArduPilot-derived (its GPS
  status names and its calibration struct are ArduPilot's), and ArduPilot's earth-frame
  acceleration (``AP_AHRS::get_accel_ef``) is exactly that. ``accel_includes_gravity=False``
  gives the kinematic acceleration instead.
- Position: local flat-earth offsets converted with the WGS84 radii of curvature at the origin,
  which is accurate to centimetres over a few hundred metres in either hemisphere; longitude is
  wrapped to -180..180 so a circle across the antimeridian stays valid.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

GRAVITY = 9.80665  # m/s^2, standard gravity

_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3


def radii_of_curvature(lat_deg: float) -> tuple[float, float]:
    """(meridional, prime-vertical) radii of curvature in metres at ``lat_deg``."""
    s = math.sin(math.radians(lat_deg))
    w = 1.0 - _WGS84_E2 * s * s
    return _WGS84_A * (1.0 - _WGS84_E2) / w**1.5, _WGS84_A / math.sqrt(w)


def wrap_pi(angle: float) -> float:
    """``angle`` in -pi..pi."""
    return math.atan2(math.sin(angle), math.cos(angle))


def wrap_lon(lon: float) -> float:
    """Longitude in -180..180 degrees."""
    return (lon + 180.0) % 360.0 - 180.0


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The true state of the vehicle at time ``t`` (SI units, angles in radians)."""

    t: float
    north: float  # m, from the origin
    east: float
    lat: float  # deg
    lon: float  # deg
    alt: float  # m above mean sea level
    velocity_n: float  # m/s
    velocity_e: float
    velocity_d: float
    accel_n: float  # m/s^2, what the device reports (see accel_includes_gravity)
    accel_e: float
    accel_d: float
    roll: float  # rad
    pitch: float
    yaw: float
    roll_rate: float  # rad/s
    pitch_rate: float
    yaw_rate: float
    track: float  # rad, course over ground
    ground_speed: float  # m/s


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A circle of ``radius`` metres flown at ``speed`` m/s around the origin.

    ``climb_amplitude`` metres of sine over ``climb_period`` seconds give the gentle altitude
    changes; ``clockwise=False`` flies the other way (banking left, negative yaw rate).
    """

    origin_lat: float = 47.397742
    origin_lon: float = 8.545594
    origin_alt: float = 488.0
    radius: float = 150.0
    speed: float = 15.0
    climb_amplitude: float = 8.0
    climb_period: float = 90.0
    clockwise: bool = True
    start_bearing: float = 0.0  # rad, bearing of the vehicle from the origin at t = 0
    accel_includes_gravity: bool = True
    baro_offset: float = 3.5  # m, the barometer's error against true altitude
    gps_alt_noise: float = 0.4  # m, amplitude of the GPS altitude wander
    seed: int = 0  # phases of the noise
    _phases: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.radius <= 0 or self.speed <= 0 or self.climb_period <= 0:
            raise ValueError("radius, speed and climb_period must be positive")
        rng = random.Random(self.seed)
        object.__setattr__(self, "_phases", tuple(rng.uniform(0, math.tau) for _ in range(6)))

    @property
    def omega(self) -> float:
        """Signed turn rate (rad/s), clockwise positive."""
        w = self.speed / self.radius
        return w if self.clockwise else -w

    def state(self, t: float) -> VehicleState:
        r, v, w = self.radius, self.speed, self.omega
        bearing = self.start_bearing + w * t  # of the vehicle as seen from the origin
        cb, sb = math.cos(bearing), math.sin(bearing)
        north, east = r * cb, r * sb
        vn, ve = -r * w * sb, r * w * cb
        an, ae = -w * w * north, -w * w * east  # centripetal, towards the origin

        k = math.tau / self.climb_period
        a = self.climb_amplitude
        height = a * math.sin(k * t)
        climb = a * k * math.cos(k * t)
        climb_accel = -a * k * k * math.sin(k * t)
        vd, ad = -climb, -climb_accel

        track = math.atan2(ve, vn)
        # Flight-path angle and its derivative: d/dt atan(c / v) = v c' / (v^2 + c^2).
        pitch = math.atan2(climb, v)
        pitch_rate = v * climb_accel / (v * v + climb * climb)
        # Constant speed and radius: a steady bank, so the roll rate is zero.
        roll = math.atan(v * w / GRAVITY)

        m_radius, n_radius = radii_of_curvature(self.origin_lat)
        lat = self.origin_lat + math.degrees(north / m_radius)
        lon = wrap_lon(
            self.origin_lon
            + math.degrees(east / (n_radius * math.cos(math.radians(self.origin_lat))))
        )
        return VehicleState(
            t=t,
            north=north,
            east=east,
            lat=lat,
            lon=lon,
            alt=self.origin_alt + height,
            velocity_n=vn,
            velocity_e=ve,
            velocity_d=vd,
            accel_n=an,
            accel_e=ae,
            accel_d=ad - GRAVITY if self.accel_includes_gravity else ad,
            roll=roll,
            pitch=pitch,
            yaw=track,
            roll_rate=0.0,
            pitch_rate=pitch_rate,
            yaw_rate=w,
            track=track,
            ground_speed=v,
        )

    def alt_gps(self, s: VehicleState) -> float:
        """GPS altitude at state ``s``: the truth plus a slow, smooth wander (deterministic)."""
        return s.alt + self.gps_alt_noise * self._wander(s.t, 0)

    def alt_baro(self, s: VehicleState) -> float:
        """Barometric altitude at state ``s``: offset from the truth, drifting slowly."""
        return s.alt + self.baro_offset + 0.3 * self._wander(s.t / 10.0, 3)

    def _wander(self, t: float, i: int) -> float:
        # Three incommensurate sines: smooth, bounded by 1, and never periodic in practice.
        p = self._phases
        return (
            0.5 * math.sin(0.37 * t + p[i])
            + 0.3 * math.sin(1.13 * t + p[i + 1])
            + 0.2 * math.sin(2.71 * t + p[i + 2])
        )
