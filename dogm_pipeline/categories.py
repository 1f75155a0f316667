"""nuScenes category names the stages agree on (CONVENTIONS.md §4)."""

from __future__ import annotations

#: Vehicle classes of CONVENTIONS.md §4 (default).
VEHICLE_CATEGORIES: tuple[str, ...] = (
    "vehicle.car",
    "vehicle.truck",
    "vehicle.bus.bendy",
    "vehicle.bus.rigid",
    "vehicle.trailer",
    "vehicle.construction",
    "vehicle.emergency.ambulance",
    "vehicle.emergency.police",
)
#: Added when two-wheelers are counted as vehicles (FIERY and LSS do; off by default).
TWO_WHEELER_CATEGORIES: tuple[str, ...] = ("vehicle.bicycle", "vehicle.motorcycle")
