"""Frames of known, plausible values, for the tests and the benchmark.

The simulator makes moving vehicles; these are single frames whose every value is chosen, so a
test can change one field and know all the others.
"""

from __future__ import annotations

from navbridge.nav.frames import DEG, NavFrame

# A frame of plausible values: level flight near Zürich with a 3D fix, GPS week 2345 (mod 1024).
LEVEL_FLIGHT = NavFrame(
    counter=1,
    state=1,
    pitch=0.05,
    roll=-0.1,
    yaw=1.0,
    yaw_gps=57.0 * DEG,
    pitch_rate=0.01,
    roll_rate=-0.02,
    yaw_rate=0.03,
    lon=8.5455940,
    lat=47.3977420,
    alt_baro=489.0,
    alt_gps=488.5,
    alt=488.25,
    velocity_n=3.0,
    velocity_e=4.0,
    velocity_d=-0.5,
    velocity_air=0.0,
    accel_n=0.1,
    accel_e=0.2,
    accel_d=-9.81,
    satellite_num=14,
    hdop=0.87,
    vdop=1.23,
    gps_status=3,
    gps_hh=12,
    gps_mm=0,
    gps_ss=0,
    temperature=25,
    HDT=0.0,
    HDG_Dev=0.0,
    redundancy=0x45,
    GPS0_DT=0.2,
    GPS1_DT=0.0,
    GPS_vn=3.0,
    GPS_ve=4.0,
    GPS_vd=-0.5,
    gps_ms=0,
    gps_day=3,
    gps_week=2345 % 1024,
    ahrs_state=0,
)
