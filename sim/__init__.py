"""pirlhfi.sim: the PMSM plant, inverter, sensors, profiles and parameters (SI units)."""
