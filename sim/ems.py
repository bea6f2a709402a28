"""Power-following energy management, Eqs. (11)–(12).

The fuel cell follows the bus demand P_in (through its DC/DC, efficiency η) within its power
limits; the battery covers the rest, P_b = P_in − η·P_fc, and takes the braking energy.
Inside the SOC window the fuel cell leans towards the target SOC; below the window it
recharges the battery, above it it idles. The fuel cell's rate limit is applied per model
step in ``sim.powersources``.

Power limits: in normal operation the stack is steered to at most its rated (continuous)
power, 6 kW in Table 3; what the drive needs beyond that comes from the battery, the usual
split of a range-extender fuel cell with a large pack. Its peak power (6.5 kW) is a reserve
the EMS uses only in one documented case: below the SOC window, where the battery must be
recharged (charge-sustaining recovery), until the SOC is back inside the window. No other
path asks for more than the rated power, and the ramp limit never overshoots its target.
"""

from __future__ import annotations

from sim.jit import njit
from sim.params import EmsParams, FuelCellParams


@njit(cache=True)
def fuel_cell_target(bus_demand_w: float, soc: float, p: EmsParams, fc: FuelCellParams) -> float:
    """Stack power the fuel cell is steered to [W]."""
    if soc < p.soc_low:
        return fc.peak_power_w  # recovery: the one use of the peak reserve
    if soc > p.soc_high:
        return fc.min_power_w
    target = bus_demand_w / fc.dcdc_efficiency + p.soc_gain_w * (p.soc_target - soc)
    return min(max(target, fc.min_power_w), fc.rated_power_w)
