"""The test FMUs: the project's own Module II and drivetrain written again in C with the same
operations in the same order as ``sim.kernels`` (so the same doubles come out), and a vehicle
that is not ours in structure (one motor, explicit Euler, its own parameters and names)."""

from __future__ import annotations

from pathlib import Path

from sim import solver
from sim.params import GRAVITY_MPS2, Preset
from sim.units import MODEL_DT, RPM_PER_RADPS, STEPS_PER_EXCHANGE
from tests.fmu.cfmu import Var, build

VEHICLE = ("mass_kg", "gear_ratio", "transmission_efficiency", "tyre_radius_m",
           "rolling_coeff", "drag_coeff", "frontal_area_m2", "air_density_kgpm3",
           "rotating_mass_factor")  # fmt: skip
MOTOR = ("n_motors", "peak_power_w", "peak_torque_nm", "max_speed_rpm", "copper_loss_coeff",
         "iron_loss_coeff", "windage_loss_coeff", "constant_loss_w")  # fmt: skip

CONSTANTS = (
    f"#define GRAVITY {GRAVITY_MPS2!r}\n#define RPM {RPM_PER_RADPS!r}\n"
    f"#define C2 {solver.C2!r}\n#define C3 {solver.C3!r}\n#define W1 {solver.W1!r}\n"
    f"#define W2 {solver.W2!r}\n#define W3 {solver.W3!r}\n#define DT {MODEL_DT!r}\n"
    f"#define STEPS {STEPS_PER_EXCHANGE}\n"
    "#define PYMAX(a, b) ((b) > (a) ? (b) : (a))\n#define PYMIN(a, b) ((b) < (a) ? (b) : (a))\n"
)

MOTOR_C = """
static double torque_limit(Inst* m, double w) {
    w = fabs(w);
    if (w * RPM >= R(max_speed_rpm)) return 0.0;
    if (w * R(peak_torque_nm) <= R(peak_power_w)) return R(peak_torque_nm);
    return R(peak_power_w) / w;
}
static double losses(Inst* m, double t, double w) {
    if (t == 0.0) return 0.0;
    w = fabs(w);
    return R(copper_loss_coeff) * t * t + R(iron_loss_coeff) * w
        + R(windage_loss_coeff) * w * w * w + R(constant_loss_w);
}
static double operate(Inst* m, double cmd, double w, double* power) {
    double lim = torque_limit(m, w);
    double t = PYMIN(PYMAX(cmd, -lim), lim);
    *power = t * w + losses(m, t, w);
    return t;
}
"""

MODULE_II_C = (
    MOTOR_C
    + """
static double rolling(Inst* m) { return R(mass_kg) * GRAVITY * R(rolling_coeff); }
static double aero(Inst* m, double v) {
    return 0.5 * R(drag_coeff) * R(frontal_area_m2) * R(air_density_kgpm3) * v * v; }
static double road(Inst* m, double v) { return (v > 0.0 ? rolling(m) : 0.0) + aero(m, v); }
static double accel(Inst* m, double v, double tr, double br) {
    double meff = R(rotating_mass_factor) * R(mass_kg);
    if (v > 0.0) return (tr - rolling(m) - aero(m, v) - br) / meff;
    double net = tr - rolling(m) - br;
    return net > 0.0 ? net / meff : 0.0;
}
static void model_init(Inst* m) {}
static void model_step(Inst* m, double t, double h) {
    double v = R(body_v), x = R(body_x);
    double omega = v / R(tyre_radius_m), f_road = road(m, v);
    double omega_m = omega * R(gear_ratio), power;
    double torque = operate(m, R(T_wheel) / (R(gear_ratio) * R(n_motors)), omega_m, &power);
    double wheel = torque * R(n_motors) * R(gear_ratio);
    double electrical = R(n_motors) * power;
    double total = wheel / R(gear_ratio);
    R(sample_v) = v; R(sample_x) = x; R(edrive_T_motor) = total / R(n_motors);
    R(edrive_T_total) = total; R(edrive_n_rpm) = omega_m * RPM; R(edrive_P_el) = electrical;
    R(road_F) = f_road;
    double tr = wheel / R(tyre_radius_m), br = R(F_brake);
    tr = tr >= 0.0 ? tr * R(transmission_efficiency) : tr / R(transmission_efficiency);
    double y0 = v, y1 = x;
    for (int i = 0; i < STEPS; i++) {
        double u = y0;
        double a1 = accel(m, u, tr, br);
        double v2 = PYMAX(u + C2 * DT * a1, 0.0);
        double a2 = accel(m, v2, tr, br);
        double v3 = PYMAX(u + C3 * DT * a2, 0.0);
        double a3 = accel(m, v3, tr, br);
        y0 = PYMAX(u + DT * (W1 * a1 + W2 * a2 + W3 * a3), 0.0);
        y1 += DT * (W1 * u + W2 * v2 + W3 * v3);
    }
    R(body_a) = (y0 - v) / h; R(body_v) = y0; R(body_x) = y1;
}
"""
)

DRIVETRAIN_C = (
    MOTOR_C
    + """
static void model_init(Inst* m) {}
static void model_step(Inst* m, double t, double h) {
    double omega = R(w_wheel) * R(gear_ratio), power;
    double torque = operate(m, R(T_demand) / (R(gear_ratio) * R(n_motors)), omega, &power);
    R(T_wheel) = torque * R(n_motors) * R(gear_ratio);
    R(P_el) = R(n_motors) * power;
    R(n_rpm) = omega * RPM;
}
"""
)


def _params(preset: Preset, names: tuple[str, ...], section: str) -> list[Var]:
    values = getattr(preset, section)
    return [Var(n, "parameter", None, float(getattr(values, n))) for n in names]


def module_ii_fmu(dest: Path, preset: Preset, **kw: object) -> Path:
    out = [("body.v", "m/s"), ("edrive.P_el", "W"), ("sample.v", "m/s"), ("sample.x", "m"),
           ("edrive.T_motor", "N.m"), ("edrive.T_total", "N.m"), ("edrive.n_rpm", "rpm"),
           ("road.F", "N"), ("body.a", "m/s2")]  # fmt: skip
    variables = [Var("T_wheel", "input", "N.m"), Var("F_brake", "input", "N")]
    variables += [Var(n, "output", u) for n, u in out] + [Var("body.x", "local", "m")]
    variables += _params(preset, VEHICLE, "vehicle") + _params(preset, MOTOR, "motor")
    return build(dest, "XilModuleII", variables, CONSTANTS + MODULE_II_C, **kw)  # type: ignore[arg-type]


MODULE_II_MAPPING = """fmu = "{fmu}"
[inputs]
wheel_torque_nm = "T_wheel"
brake_force_n = "F_brake"
[outputs]
vehicle_speed_mps = "body.v"
motor_power_w = "edrive.P_el"
[signals]
vehicle_speed_mps = "sample.v"
distance_m = "sample.x"
motor_torque_nm = "edrive.T_motor"
motor_torque_total_nm = "edrive.T_total"
motor_speed_rpm = "edrive.n_rpm"
road_load_n = "road.F"
[record]
"body.a" = "fmu_accel_mps2"
"""


def drivetrain_fmu(dest: Path, preset: Preset, **kw: object) -> Path:
    variables = [Var("T_demand", "input", "N.m"), Var("w_wheel", "input", "rad/s")]
    variables += [Var("T_wheel", "output", "N.m"), Var("P_el", "output", "W")]
    variables += [Var("n_rpm", "output", "1/min")]
    variables += _params(preset, ("gear_ratio",), "vehicle") + _params(preset, MOTOR, "motor")
    return build(dest, "XilDrivetrain", variables, CONSTANTS + DRIVETRAIN_C, **kw)  # type: ignore[arg-type]


DRIVETRAIN_MAPPING = """fmu = "{fmu}"
[inputs]
wheel_torque_nm = "T_demand"
wheel_speed_radps = "w_wheel"
[outputs]
wheel_torque_nm = "T_wheel"
electrical_power_w = "P_el"
motor_speed_rpm = "n_rpm"
"""

SIMPLE_C = """
static void model_init(Inst* m) {}
static void model_step(Inst* m, double t, double h) {
    const double g = 9.81, rho = 1.2;
    double tq = R(drive_T_wheel);
    if (tq > R(drive_T_max)) tq = R(drive_T_max);
    if (tq < -R(drive_T_max)) tq = -R(drive_T_max);
    int n = (int)(h / 0.001 + 0.5);
    double v = R(body_v), p = 0.0, v0 = v;
    for (int i = 0; i < n; i++) {
        double w = v / R(wheel_r), mech = tq * w;
        p += (mech > 0.0 ? mech / R(edrive_eta) : mech * R(edrive_eta)) / n;
        double resist = 0.5 * rho * R(body_CdA) * v * v
            + (v > 0.0 ? R(body_m) * g * R(body_crr) : 0.0);
        double f = tq / R(wheel_r) - resist - (v > 0.0 ? R(brake_F) : 0.0);
        if (v <= 0.0 && f < 0.0) f = 0.0;
        v += 0.001 * f / R(body_m);
        if (v < 0.0) v = 0.0;
        R(body_x) += 0.001 * v;
    }
    R(body_a) = (v - v0) / h; R(body_v) = v; R(edrive_P_el) = p;
}
"""


def simple_vehicle_fmu(dest: Path, **kw: object) -> Path:
    """A vehicle not ours: one motor, Euler at 1 ms, N·m written with the middle dot."""
    variables = [Var("drive.T_wheel", "input", "N·m"), Var("brake.F", "input", "N")]
    variables += [Var("body.v", "output", "m/s"), Var("edrive.P_el", "output", "W")]
    variables += [Var("body.a", "output", "m/s2"), Var("body.x", "output", "m")]
    variables += [Var("body.m", "parameter", "kg", 1500.0), Var("body.CdA", "parameter", None, 0.7),
                  Var("body.crr", "parameter", None, 0.01), Var("wheel.r", "parameter", "m", 0.3),
                  Var("edrive.eta", "parameter", None, 0.9),
                  Var("drive.T_max", "parameter", "N.m", 3000.0)]  # fmt: skip
    return build(dest, "SimpleVehicle", variables, SIMPLE_C, **kw)  # type: ignore[arg-type]


SIMPLE_MAPPING = """fmu = "{fmu}"
[inputs]
wheel_torque_nm = "drive.T_wheel"
brake_force_n = "brake.F"
[outputs]
vehicle_speed_mps = "body.v"
motor_power_w = "edrive.P_el"
[signals]
distance_m = "body.x"
[parameters]
"body.m" = 1650.0
[record]
"body.a" = "fmu_accel_mps2"
"""


def write_mapping(path: Path, template: str, fmu: Path, extra: str = "") -> Path:
    path.write_text(template.format(fmu=fmu.name) + extra, encoding="utf-8")
    return path
