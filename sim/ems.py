"""Power-following energy management, Eqs. (11)–(12).

The fuel cell follows the bus demand P_in (through its DC/DC, efficiency η) within its power
limits; the battery covers the rest, P_b = P_in − η·P_fc, and takes the braking energy.
Inside the SOC window the fuel cell leans towards the target SOC; below the window it runs at
peak power to recharge, above it it idles. The fuel cell's rate limit is applied per model step
in ``sim.powersources``.
"""

from __future__ import annotations

from numba import njit

from sim.params import EmsParams, FuelCellParams


@njit(cache=True)
def fuel_cell_target(bus_demand_w: float, soc: float, p: EmsParams, fc: FuelCellParams) -> float:
    """Stack power the fuel cell is steered to [W]."""
    if soc < p.soc_low:
        target = fc.peak_power_w
    elif soc > p.soc_high:
        target = fc.min_power_w
    else:
        target = bus_demand_w / fc.dcdc_efficiency + p.soc_gain_w * (p.soc_target - soc)
    return min(max(target, fc.min_power_w), fc.peak_power_w)
