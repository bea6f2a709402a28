"""The project's Module I (driver, ECU, EMS, fuel cell, battery: ``sim.kernels.module_i_exchange``)
written again in C with the same operations in the same order, as an FMI 2.0 FMU. The cycle
the driver follows is a resource of the FMU (``resources/cycle.bin``: the reference speed and
the preview the built-in Module I computes)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sim import fuelcell
from sim.cycles import DriveCycle
from sim.modules import ModuleI
from sim.params import Preset
from tests.fmu.cfmu import Var, build
from tests.fmu.models import CONSTANTS

SECTIONS = {"veh": "vehicle", "mot": "motor", "fc": "fuel_cell", "bat": "battery",
            "drv": "driver", "ems": "ems"}  # fmt: skip

MODULE_I_C = f"""
#include <stdio.h>
#define HAS_INSTANTIATE
#define LHV_V {fuelcell.LHV_VOLTAGE_V!r}
#define H2_M {fuelcell.H2_MOLAR_MASS_G_PER_MOL!r}
#define FARADAY {fuelcell.FARADAY_C_PER_MOL!r}
#define PI {math.pi!r}
#define XDT 0.01
"""
MODULE_I_C += """
typedef struct { long n, k; double *vref, *vprev, *aprev; double y[8]; double integral, pedal; } M1;
enum { U_C, P_FC_CMD, SOC, TEMP_C, H2_G, E_FC_J, E_BATT_J, E_UNMET_J };
#define D ((M1*)m->data)

static int model_instantiate(Inst* m, const char* res) {
    char path[4096];
    const char* dir = strncmp(res, "file://", 7) == 0 ? res + 7 : res;
    snprintf(path, sizeof path, "%s/cycle.bin", dir);
    FILE* f = fopen(path, "rb");
    if (!f) return 0;
    M1* d = calloc(1, sizeof(M1));
    double n;
    if (fread(&n, sizeof n, 1, f) != 1) { fclose(f); free(d); return 0; }
    d->n = (long)n;
    d->vref = malloc(3 * d->n * sizeof(double));
    d->vprev = d->vref + d->n; d->aprev = d->vprev + d->n;
    long got = (long)fread(d->vref, sizeof(double), 3 * d->n, f);
    fclose(f);
    if (got != 3 * d->n) { free(d->vref); free(d); return 0; }
    m->data = d;
    return 1;
}
static void model_free(Inst* m) { if (m->data) { free(D->vref); free(m->data); } }

static double torque_limit(Inst* m, double w) {
    w = fabs(w);
    if (w * RPM >= R(mot_max_speed_rpm)) return 0.0;
    if (w * R(mot_peak_torque_nm) <= R(mot_peak_power_w)) return R(mot_peak_torque_nm);
    return R(mot_peak_power_w) / w;
}
static double motor_power(Inst* m, double t, double w) {
    double loss = 0.0;
    if (t != 0.0) { double a = fabs(w);
        loss = R(mot_copper_loss_coeff) * t * t + R(mot_iron_loss_coeff) * a
            + R(mot_windage_loss_coeff) * a * a * a + R(mot_constant_loss_w); }
    return t * w + loss;
}
static double fc_current(Inst* m, double p, double uc) {
    if (p <= 0.0) return 0.0;
    double head = R(fc_emf_v) - uc;
    double disc = head * head - 4.0 * R(fc_internal_resistance_ohm) * p / R(fc_cells);
    if (disc <= 0.0) return head / (2.0 * R(fc_internal_resistance_ohm));
    return (head - sqrt(disc)) / (2.0 * R(fc_internal_resistance_ohm));
}
static double fc_cell_v(Inst* m, double i, double uc) {
    return R(fc_emf_v) - i * R(fc_internal_resistance_ohm) - uc; }
static double ocv(Inst* m, double soc) {
    double x = PYMIN(PYMAX(soc, 0.0), 1.0) * (21 - 1);
    int i = PYMIN((int)x, 21 - 2);
    double w = x - i;
    const double* o = &R(bat_ocv_v_0);
    return o[i] + w * (o[i + 1] - o[i]);
}
static double b_current(Inst* m, double p, double soc) {
    double v_oc = ocv(m, soc) * R(bat_series);
    double r = R(bat_cell_resistance_ohm) * R(bat_series) / R(bat_parallel);
    double disc = v_oc * v_oc - 4.0 * r * p;
    if (disc <= 0.0) return v_oc / (2.0 * r);
    return (v_oc - sqrt(disc)) / (2.0 * r);
}
static double b_volt(Inst* m, double i, double soc) {
    return (ocv(m, soc) - i / R(bat_parallel) * R(bat_cell_resistance_ohm)) * R(bat_series); }
static double hi_lim(Inst* m, double soc) { return soc > 0.0 ? R(bat_max_discharge_a) : 0.0; }
static double lo_lim(Inst* m, double soc) { return soc < 1.0 ? R(bat_max_charge_a) : 0.0; }
static double b_limited(Inst* m, double p, double soc) {
    return PYMIN(PYMAX(b_current(m, p, soc), lo_lim(m, soc)), hi_lim(m, soc)); }
static void rates(Inst* m, double soc, double temp, double pb, double* out) {
    double i = b_limited(m, pb, soc);
    double p = b_volt(m, i, soc) * i;
    double ic = i / R(bat_parallel);
    double heat = ic * ic * R(bat_cell_resistance_ohm);
    double r = R(bat_cell_radius_m);
    double surface = 2.0 * PI * r * R(bat_cell_height_m) + 2.0 * PI * r * r;
    double cooling = R(bat_convection_wpm2k) * surface * (temp - R(bat_ambient_c));
    double mass = R(bat_cell_density_kgpm3) * PI * (r * r) * R(bat_cell_height_m);
    out[0] = -i / (R(bat_cell_capacity_as) * R(bat_parallel));
    out[1] = (heat - cooling) / (mass * R(bat_cell_heat_capacity_jpkgk));
    out[2] = p; out[3] = pb - p;
}
static void model_init(Inst* m) {
    D->y[P_FC_CMD] = R(fc_min_power_w); D->y[SOC] = R(bat_initial_soc);
    D->y[TEMP_C] = R(bat_ambient_c);
}
"""
MODULE_I_C += Path(__file__).with_name("module_i_step.c").read_text()


def cycle_resource(preset: Preset, cycle: DriveCycle) -> bytes:
    """The reference and preview arrays exactly as ``sim.modules.ModuleI`` computes them."""
    m = ModuleI(preset, cycle)
    arrays = (m._v_ref, m._v_preview, m._a_preview)
    return np.concatenate([[float(len(m._v_ref))], *arrays]).astype("<f8").tobytes()


def module_i_fmu(dest: Path, preset: Preset, cycle: DriveCycle) -> Path:
    variables = [Var("v", "input", "m/s"), Var("P_motor", "input", "W")]
    variables += [Var("T_wheel", "output", "N.m"), Var("F_brake", "output", "N")]
    variables += [Var(f"row.{c}", "output") for c in ModuleI.SIGNALS]
    for short, section in SECTIONS.items():
        values = getattr(preset, section)
        for name, value in zip(type(values)._fields, values, strict=True):
            if isinstance(value, tuple):
                variables += [Var(f"{short}.{name}_{i}", "parameter", None, float(x))
                              for i, x in enumerate(value)]  # fmt: skip
            else:
                variables.append(Var(f"{short}.{name}", "parameter", None, float(value)))
    return build(dest, "XilModuleI", variables, CONSTANTS + MODULE_I_C,
                 resources={"cycle.bin": cycle_resource(preset, cycle)})  # fmt: skip


MODULE_I_MAPPING = """fmu = "{fmu}"
[inputs]
vehicle_speed_mps = "v"
motor_power_w = "P_motor"
[outputs]
wheel_torque_nm = "T_wheel"
brake_force_n = "F_brake"
[signals]
""" + "".join(f'{c} = "row.{c}"\n' for c in ModuleI.SIGNALS)
