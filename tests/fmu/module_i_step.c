/* One exchange of Module I: sim.kernels.module_i_exchange, operation for operation. */
static void model_step(Inst* m, double t, double h) {
    M1* d = D;
    double* y = d->y;
    long k = d->k < d->n - 1 ? d->k : d->n - 1;
    double v_ref = d->vref[k], v_p = d->vprev[k], a_p = d->aprev[k];
    double v = R(v), pm = R(P_motor);
    /* driver.force_demand */
    double force;
    if (v_ref <= 0.0 && v_p <= 0.0 && v < 0.1) { force = 0.0; d->integral = 0.0; }
    else {
        double error = v_ref - v;
        double integral = d->integral + error * XDT;
        double limit = R(drv_integral_limit_n) / R(drv_ki_n_per_m);
        integral = PYMIN(PYMAX(integral, -limit), limit);
        double rolling = v_p > 0.0 ? R(drv_nominal_f0_n) : 0.0;
        double nominal = R(drv_nominal_mass_kg) * a_p + rolling + R(drv_nominal_f2_n_s2pm2) * v_p * v_p;
        double command = nominal + R(drv_kp_n_per_mps) * error + R(drv_ki_n_per_m) * integral;
        double alpha = 1.0 - exp(-XDT / R(drv_reaction_s));
        force = d->pedal + alpha * (command - d->pedal);
        d->integral = integral;
    }
    d->pedal = force;
    double bus = pm + R(ems_auxiliary_power_w);
    /* powersources.outputs */
    double i_fc = fc_current(m, y[P_FC_CMD], y[U_C]);
    double u_fc = R(fc_cells) * fc_cell_v(m, i_fc, y[U_C]);
    double p_fc = u_fc * i_fc;
    double i_b = b_limited(m, bus - R(fc_dcdc_efficiency) * p_fc, y[SOC]);
    double u_b = b_volt(m, i_b, y[SOC]);
    double p_b = u_b * i_b;
    double soc = y[SOC];
    double i_high = hi_lim(m, soc), i_low = lo_lim(m, soc);
    /* ecu.command */
    double fc_bus = R(fc_dcdc_efficiency) * p_fc, aux = R(ems_auxiliary_power_w);
    double omega = v / R(veh_tyre_radius_m) * R(veh_gear_ratio);
    double per_motor = R(mot_n_motors) * R(veh_gear_ratio);
    double t_max = torque_limit(m, omega) * per_motor;
    double drive, brake;
    if (force >= 0.0) {
        drive = PYMIN(force * R(veh_tyre_radius_m) / R(veh_transmission_efficiency), t_max);
        double available = fc_bus + i_high * u_b - aux;
        double need = R(mot_n_motors) * motor_power(m, drive / per_motor, omega);
        if (need > available && need > 0.0) drive *= PYMAX(available, 0.0) / need;
        brake = 0.0;
    } else {
        double regen = force * R(veh_tyre_radius_m) * R(veh_transmission_efficiency);
        regen = PYMAX(regen, -t_max);
        if (v < 1.5) regen *= v / 1.5;
        double absorbable = -i_low * u_b + fc_bus - aux;
        double back = -R(mot_n_motors) * motor_power(m, regen / per_motor, omega);
        if (back > absorbable) regen *= PYMAX(absorbable, 0.0) / back;
        double tw = regen / R(veh_tyre_radius_m);
        double rf = tw >= 0.0 ? tw * R(veh_transmission_efficiency) : tw / R(veh_transmission_efficiency);
        drive = regen;
        brake = PYMAX(-force + rf, 0.0);
    }
    /* ems.fuel_cell_target */
    double target;
    if (soc < R(ems_soc_low)) target = R(fc_peak_power_w);
    else if (soc > R(ems_soc_high)) target = R(fc_min_power_w);
    else {
        target = bus / R(fc_dcdc_efficiency) + R(ems_soc_gain_w) * (R(ems_soc_target) - soc);
        target = PYMIN(PYMAX(target, R(fc_min_power_w)), R(fc_rated_power_w));
    }
    R(T_wheel) = drive; R(F_brake) = brake;
    R(row_vehicle_speed_ref_mps) = v_ref; R(row_torque_demand_nm) = drive;
    R(row_brake_force_n) = brake; R(row_bus_demand_w) = bus;
    R(row_fc_power_w) = p_fc; R(row_fc_power_target_w) = target;
    R(row_fc_current_a) = i_fc; R(row_fc_voltage_v) = u_fc;
    R(row_fc_efficiency) = i_fc > 0.0 ? u_fc / R(fc_cells) / LHV_V : 0.0;
    R(row_h2_consumed_g) = y[H2_G]; R(row_battery_power_w) = p_b;
    R(row_battery_current_a) = i_b; R(row_battery_voltage_v) = u_b;
    R(row_battery_soc_pct) = soc * 100.0; R(row_battery_temp_c) = y[TEMP_C];
    /* powersources.advance */
    double ramp = R(fc_ramp_rate_wps) * DT;
    for (int s = 0; s < STEPS; s++) {
        y[P_FC_CMD] += PYMIN(PYMAX(target - y[P_FC_CMD], -ramp), ramp);
        double ic = fc_current(m, y[P_FC_CMD], y[U_C]);
        double pf = R(fc_cells) * fc_cell_v(m, ic, y[U_C]) * ic;
        double pb = bus - R(fc_dcdc_efficiency) * pf;
        double so = y[SOC], te = y[TEMP_C], r1[4], r2[4], r3[4];
        rates(m, so, te, pb, r1);
        rates(m, so + C2 * DT * r1[0], te + C2 * DT * r1[1], pb, r2);
        rates(m, so + C3 * DT * r2[0], te + C3 * DT * r2[1], pb, r3);
        y[SOC] = so + DT * (W1 * r1[0] + W2 * r2[0] + W3 * r3[0]);
        y[TEMP_C] = te + DT * (W1 * r1[1] + W2 * r2[1] + W3 * r3[1]);
        y[E_BATT_J] += DT * (W1 * r1[2] + W2 * r2[2] + W3 * r3[2]);
        y[E_UNMET_J] += DT * (W1 * r1[3] + W2 * r2[3] + W3 * r3[3]);
        y[H2_G] += DT * (R(fc_cells) * ic * H2_M / (2.0 * FARADAY));
        y[E_FC_J] += DT * pf;
        double target_u = ic * R(fc_equivalent_resistance_ohm);
        double tau = R(fc_equivalent_resistance_ohm) * R(fc_equivalent_capacitance_f);
        y[U_C] = target_u + (y[U_C] - target_u) * exp(-DT / tau);
    }
    d->k++;
}
