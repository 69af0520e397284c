"""Who the bridge is on the MAVLink network (mavlink-mapping.md, "Identity").

- ``vehicle`` (the default): the configured system id (default 1), component id 1
  (MAV_COMP_ID_AUTOPILOT1), MAV_AUTOPILOT_GENERIC and the configured vehicle MAV_TYPE.
  QGroundControl creates a vehicle only for component 1 with a vehicle-like type, and MAVProxy
  ignores heartbeats from MAV_AUTOPILOT_INVALID, so this is what a ground station needs to show
  the unit on its own.
- ``component``, beside a real autopilot: the autopilot's system id, component 220
  (MAV_COMP_ID_GPS) by default, MAV_AUTOPILOT_INVALID so nobody mistakes it for the autopilot,
  and MAV_TYPE_IMU (40) when the component id is one of the IMU ids (200..202), else
  MAV_TYPE_GPS (41).

A ``component_id`` set in the configuration overrides the default in both roles
(``MavlinkConfig.effective_component_id``); the configuration hands over the numbers
(``config.core_settings``).
"""

from __future__ import annotations

from dataclasses import dataclass

from navbridge.mavlink.dialect import mavlink

MAVLINK_VERSION = 3  # HEARTBEAT.mavlink_version: always 3 for MAVLink 1 and 2 alike

_IMU_COMPONENTS = range(mavlink.MAV_COMP_ID_IMU, mavlink.MAV_COMP_ID_IMU_3 + 1)


@dataclass(frozen=True, slots=True)
class Identity:
    system_id: int
    component_id: int
    mav_type: int  # HEARTBEAT.type, a MAV_TYPE
    autopilot: int  # HEARTBEAT.autopilot, a MAV_AUTOPILOT
    role: str  # "vehicle" or "component"

    @property
    def is_vehicle(self) -> bool:
        return self.role == "vehicle"

    @classmethod
    def of(cls, role: str, system_id: int, component_id: int, vehicle_type: int) -> Identity:
        """The identity of ``role`` ("vehicle" or "component"); ``vehicle_type`` is the
        vehicle's MAV_TYPE (a component's follows from its id)."""
        compid = component_id
        if role == "vehicle":
            return cls(
                system_id=system_id,
                component_id=compid,
                mav_type=vehicle_type,
                autopilot=mavlink.MAV_AUTOPILOT_GENERIC,
                role="vehicle",
            )
        mav_type = mavlink.MAV_TYPE_IMU if compid in _IMU_COMPONENTS else mavlink.MAV_TYPE_GPS
        return cls(
            system_id=system_id,
            component_id=compid,
            mav_type=mav_type,
            autopilot=mavlink.MAV_AUTOPILOT_INVALID,
            role="component",
        )
