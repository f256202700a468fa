"""Fossen hydrodynamics of the vehicle (damping, added mass, buoyancy, surface, current)."""

from usim.physics.hydro import SURFACE_Z, CurrentParams, Hydrodynamics, WaterCurrent

__all__ = ["SURFACE_Z", "CurrentParams", "Hydrodynamics", "WaterCurrent"]
