within ;
package pneumatics_modelica_export "Robot III pneumatics: PWM-driven 3-way valves, double-acting cylinders, linkages, the 24-joint actuator set"

  type Pressure = Real(final quantity="Pressure", final unit="Pa", nominal=1e5, min=0.0) "Absolute pressure";
  type MassFlowRate = Real(final quantity="MassFlowRate", final unit="kg/s") "Mass flow rate";
  type Mass = Real(final quantity="Mass", final unit="kg", min=0.0) "Mass";
  type Volume = Real(final quantity="Volume", final unit="m3") "Volume";
  type Area = Real(final quantity="Area", final unit="m2") "Area";
  type Length = Real(final quantity="Length", final unit="m") "Length";
  type Velocity = Real(final quantity="Velocity", final unit="m/s") "Velocity";
  type Force = Real(final quantity="Force", final unit="N") "Force";
  type Torque = Real(final quantity="Torque", final unit="N.m") "Torque";
  type Angle = Real(final quantity="Angle", final unit="rad") "Angle";
  type AngularVelocity = Real(final quantity="AngularVelocity", final unit="rad/s") "Angular velocity";
  type Temperature = Real(final quantity="ThermodynamicTemperature", final unit="K", min=0.0) "Temperature";
  type Time = Real(final quantity="Time", final unit="s") "Time";
  type Frequency = Real(final quantity="Frequency", final unit="Hz") "Frequency";
  type SonicConductance = Real(final unit="m3/(s.Pa)") "ISO 6358 sonic conductance C";
  type SpecificGasConstant = Real(final unit="J/(kg.K)") "Specific gas constant";
  type TranslationalDamping = Real(final unit="N.s/m") "Viscous damping coefficient";
  type TranslationalStiffness = Real(final unit="N/m") "Spring stiffness";

  connector GasPort "Pneumatic port: absolute pressure and mass flow rate into the component"
    Pressure p "Absolute pressure at the port";
    flow MassFlowRate m_flow "Mass flow rate into the component through the port";
  end GasPort;

  model IsoOrifice "ISO 6358 flow path between two ports, scaled by an opening in [0, 1]"
    GasPort port_a "Side a (flow a -> b is positive)";
    GasPort port_b "Side b";
    input Real opening(unit="1") "Fraction of the path that is open";
    parameter SonicConductance C "Sonic conductance";
    parameter Real b(unit="1") "Critical pressure ratio";
    parameter Real r_lam(unit="1") "Pressure ratio above which the flow is linearised (laminar patch)";
    parameter Temperature T "Upstream gas temperature";
    parameter Temperature T_ref = 293.15 "ISO 8778 reference temperature";
    parameter Pressure p_ref = 100000.0 "ISO 8778 reference pressure";
    parameter SpecificGasConstant R_gas "Specific gas constant";
    MassFlowRate m_flow "Mass flow rate from a to b";
  protected
    Real rho_ref(unit="kg/m3") "Reference density of ISO 6358";
    Pressure p_up "Upstream pressure";
    Pressure p_dn "Downstream pressure";
    Real r(unit="1") "Pressure ratio downstream/upstream";
    Real phi_lam(unit="1") "Subsonic flow function at r_lam";
    Real phi(unit="1") "Flow function: 1 when choked, the ISO 6358 ellipse when subsonic, linear near r = 1";
    Real dir(unit="1") "+1 for flow a -> b, -1 for b -> a";
  equation
    rho_ref = p_ref / (R_gas * T_ref);
    dir = if port_a.p >= port_b.p then 1.0 else -1.0;
    p_up = if port_a.p >= port_b.p then port_a.p else port_b.p;
    p_dn = if port_a.p >= port_b.p then port_b.p else port_a.p;
    r = p_dn / p_up;
    phi_lam = sqrt(1.0 - ((r_lam - b) / (1.0 - b))^2);
    phi = if r <= b then 1.0 else if r <= r_lam then sqrt(1.0 - ((r - b) / (1.0 - b))^2) else phi_lam * (1.0 - r) / (1.0 - r_lam);
    m_flow = opening * dir * C * rho_ref * p_up * sqrt(T_ref / T) * phi;
    port_a.m_flow = m_flow;
    port_b.m_flow = -m_flow;
  end IsoOrifice;

  model PressureSource "Ideal pressure source (supply or atmosphere)"
    GasPort port "Port at the source pressure";
    parameter Pressure p_source "Absolute source pressure";
  equation
    port.p = p_source;
  end PressureSource;

  model Valve3Way "3-way solenoid valve: connects its port to supply or exhaust; PWM or cycle-averaged drive, opening/closing lag"
    GasPort port "Working port (to the cylinder chamber)";
    input Real duty(unit="1") "Duty cycle command in [0, 1] (clamped)";
    parameter Real invert(unit="1") = 0.0 "1: complementary valve (open to supply while the PWM signal is low)";
    parameter Real switching(unit="1") "Drive mode: 1 true PWM switching, 0 cycle-averaged duty";
    parameter Frequency f_pwm "PWM frequency";
    parameter Real phase(unit="1") = 0.0 "Carrier phase offset in periods, in [0, 1) (interleaved PWM)";
    parameter Time delay_open "Opening delay (time constant of the spool lag towards supply)";
    parameter Time delay_close "Closing delay (time constant of the spool lag towards exhaust)";
    parameter Pressure p_supply "Absolute supply pressure";
    parameter Pressure p_atm "Atmospheric (exhaust) pressure";
    parameter SonicConductance C "Sonic conductance of each flow path";
    parameter Real b(unit="1") "Critical pressure ratio";
    parameter Real r_lam(unit="1") "Laminar-patch pressure ratio";
    parameter Temperature T "Supply gas temperature";
    parameter SpecificGasConstant R_gas "Specific gas constant";
    Real s(unit="1", start=0.5, fixed=true) "Spool position: 1 supply -> port, 0 port -> exhaust";
    Real cmd(unit="1") "Spool command after the PWM (or averaged duty)";
    IsoOrifice supplyPath(C=C, b=b, r_lam=r_lam, T=T, R_gas=R_gas) "Supply -> port";
    IsoOrifice exhaustPath(C=C, b=b, r_lam=r_lam, T=T, R_gas=R_gas) "Port -> exhaust";
    PressureSource supply(p_source=p_supply) "Supply line";
    PressureSource exhaust(p_source=p_atm) "Exhaust to atmosphere";
  protected
    Real d(unit="1") "Clamped duty";
    Real pwm(unit="1") "PWM signal of the duty (or the duty itself when averaged)";
    Real carrier(unit="1") "Sawtooth carrier in [0, 1) at f_pwm";
  equation
    d = if duty < 0.0 then 0.0 else if duty > 1.0 then 1.0 else duty;
    carrier = time * f_pwm + phase - floor(time * f_pwm + phase);
    pwm = if switching > 0.5 then (if carrier < d then 1.0 else 0.0) else d;
    cmd = invert * (1.0 - pwm) + (1.0 - invert) * pwm;
    der(s) = (cmd - s) / (if cmd > s then delay_open else delay_close);
    supplyPath.opening = s;
    exhaustPath.opening = 1.0 - s;
    connect(supply.port, supplyPath.port_a);
    connect(exhaustPath.port_b, exhaust.port);
    connect(supplyPath.port_b, port);
    connect(exhaustPath.port_a, port);
  end Valve3Way;

  model Chamber "Cylinder chamber: adiabatic filling, volume from piston travel, dead volume"
    GasPort port "Gas port";
    input Length x_len "Piston travel that enlarges this chamber (clamped to [0, stroke])";
    input Velocity v_len "Rate of x_len";
    parameter Area A "Piston area on this side";
    parameter Length stroke "Stroke";
    parameter Volume V_dead "Dead volume";
    parameter Real kappa(unit="1") "Heat capacity ratio (1: isothermal)";
    parameter SpecificGasConstant R_gas "Specific gas constant";
    parameter Temperature T "Temperature of the inflowing gas";
    parameter Pressure p_start "Initial chamber pressure";
    Pressure p(start=p_start, fixed=true) "Chamber pressure";
    Real m_in(unit="kg", start=0.0, fixed=true) "Net air mass that entered the chamber since t = 0";
    Volume V "Chamber volume";
    Real dV(unit="m3/s") "Rate of the chamber volume";
  equation
    V = V_dead + A * (if x_len < 0.0 then 0.0 else if x_len > stroke then stroke else x_len);
    dV = if x_len < 0.0 or x_len > stroke then 0.0 else A * v_len;
    port.p = p;
    der(p) = kappa * R_gas * T / V * port.m_flow - kappa * p / V * dV;
    der(m_in) = port.m_flow;
  end Chamber;

  model DoubleActingCylinder "Double-acting cylinder: cap chamber A, rod chamber B, end stops, Stribeck friction"
    GasPort port_a "Cap-side port";
    GasPort port_b "Rod-side port";
    input Length x "Piston position in [0, stroke] (0: retracted)";
    input Velocity v "Piston velocity";
    parameter Length bore "Bore";
    parameter Length rod "Rod diameter";
    parameter Length stroke "Stroke";
    parameter Volume V_dead "Dead volume per chamber";
    parameter Real kappa(unit="1") "Heat capacity ratio";
    parameter SpecificGasConstant R_gas "Specific gas constant";
    parameter Temperature T "Gas temperature";
    parameter Pressure p_atm "Ambient pressure on the rod";
    parameter Force F_s "Static (breakaway) friction";
    parameter Force F_c "Coulomb friction";
    parameter Velocity v_s "Stribeck velocity";
    parameter TranslationalDamping b_v "Viscous friction";
    parameter Velocity v_eps = 1e-3 "Velocity of the tanh regularisation of sign(v)";
    parameter TranslationalStiffness k_stop = 1e6 "End-stop stiffness";
    parameter TranslationalDamping d_stop = 1e3 "End-stop damping";
    final parameter Area A_a = 3.14159265358979 * bore^2 / 4.0 "Cap-side area";
    final parameter Area A_b = 3.14159265358979 * (bore^2 - rod^2) / 4.0 "Rod-side (annulus) area";
    Chamber chamberA(A=A_a, stroke=stroke, V_dead=V_dead, kappa=kappa, R_gas=R_gas, T=T,
      p_start=p_atm) "Cap chamber";
    Chamber chamberB(A=A_b, stroke=stroke, V_dead=V_dead, kappa=kappa, R_gas=R_gas, T=T,
      p_start=p_atm) "Rod chamber";
    Force F "Piston force on the rod, positive extending";
    Force F_friction "Friction force (opposes v)";
    Force F_stop "End-stop force";
  equation
    chamberA.x_len = x;
    chamberA.v_len = v;
    chamberB.x_len = stroke - x;
    chamberB.v_len = -v;
    connect(port_a, chamberA.port);
    connect(port_b, chamberB.port);
    F_friction = (F_c + (F_s - F_c) * exp(-(v / v_s)^2)) * tanh(v / v_eps) + b_v * v;
    F_stop = if x < 0.0 then -k_stop * x - d_stop * v else if x > stroke then -k_stop * (x - stroke) - d_stop * v else 0.0;
    F = chamberA.p * A_a - chamberB.p * A_b - p_atm * (A_a - A_b) - F_friction + F_stop;
  end DoubleActingCylinder;

  model FlowMultiplier "n identical branches in parallel: port_a carries n times the flow of port_b"
    GasPort port_a "Common side (e.g. the valve)";
    GasPort port_b "One of the n identical branches (e.g. one cylinder chamber)";
    parameter Real n(unit="1") "Number of identical branches";
  equation
    port_a.p = port_b.p;
    port_a.m_flow + n * port_b.m_flow = 0.0;
  end FlowMultiplier;

  model Linkage "Cylinder pinned at distances a and b from the joint axis: angle <-> piston position, force <-> torque"
    input Angle q "Joint angle";
    input AngularVelocity qd "Joint velocity";
    input Force F "Force of one cylinder";
    parameter Length a "Distance joint axis - cylinder pin on the proximal link";
    parameter Length b "Distance joint axis - rod pin on the distal link";
    parameter Angle phi0 "Angle between the pin radii at q = 0";
    parameter Real sgn(unit="1") "+1 or -1: direction of phi with q";
    parameter Real n_cyl(unit="1") "Number of identical cylinders acting in parallel";
    parameter Length stroke "Cylinder stroke";
    Angle phi "Angle between the pin radii";
    Length L "Pin-to-pin length";
    Real r(unit="m/rad") "Moment arm dL/dq";
    Length x "Piston position (mid-stroke where phi = pi/2)";
    Velocity v "Piston velocity";
    Torque tau "Joint torque of all cylinders";
  equation
    phi = phi0 + sgn * q;
    L = sqrt(a^2 + b^2 - 2.0 * a * b * cos(phi));
    r = sgn * a * b * sin(phi) / L;
    x = L - sqrt(a^2 + b^2) + stroke / 2.0;
    v = r * qd;
    tau = n_cyl * F * r;
  end Linkage;

  model JointActuator "One joint: a pair of complementary 3-way valves feeding n_cyl identical cylinders, linkage"
    // top-level inputs/outputs are declared Real (pymoca 0.12 drops the input/output prefix of derived types)
    input Real duty(unit="1") "Duty cycle of the cap-side valve in [0, 1]";
    input Real q(unit="rad") "Joint angle";
    input Real qd(unit="rad/s") "Joint velocity";
    output Real tau(unit="N.m") "Joint torque";
    output Real p_a(unit="Pa") "Cap-chamber pressure";
    output Real p_b(unit="Pa") "Rod-chamber pressure";
    output Real F(unit="N") "Piston force of one cylinder";
    output Real x(unit="m") "Piston position";
    output Real mdot_a(unit="kg/s") "Mass flow into the cap chamber of one cylinder";
    output Real mdot_b(unit="kg/s") "Mass flow into the rod chamber of one cylinder";
    output Real V_a(unit="m3") "Cap-chamber volume";
    output Real V_b(unit="m3") "Rod-chamber volume";
    output Real m_supply(unit="kg") "Air mass drawn from the supply by the joint's two valves since t = 0";
    parameter Real n_cyl(unit="1") "Number of cylinders";
    parameter Length a "Linkage pin distance a";
    parameter Length b "Linkage pin distance b";
    parameter Angle phi0 "Linkage angle at q = 0";
    parameter Real sgn(unit="1") "Linkage direction";
    parameter Real pwm_phase(unit="1") "Carrier phase of this joint's valve pair in periods (interleaved PWM)";
    parameter Real switching(unit="1") "Drive mode: 1 PWM switching, 0 cycle-averaged";
    parameter Frequency f_pwm "PWM frequency";
    parameter Time delay_open "Valve opening delay";
    parameter Time delay_close "Valve closing delay";
    parameter Pressure p_supply "Absolute supply pressure";
    parameter Pressure p_atm "Atmospheric pressure";
    parameter Temperature T "Gas temperature";
    parameter SpecificGasConstant R_gas "Specific gas constant";
    parameter Real kappa(unit="1") "Heat capacity ratio";
    parameter SonicConductance C "Valve sonic conductance";
    parameter Real b_crit(unit="1") "Valve critical pressure ratio";
    parameter Real r_lam(unit="1") "Valve laminar-patch pressure ratio";
    parameter Length bore "Cylinder bore";
    parameter Length rod "Rod diameter";
    parameter Length stroke "Stroke";
    parameter Volume V_dead "Dead volume per chamber";
    parameter Force F_s "Static friction";
    parameter Force F_c "Coulomb friction";
    parameter Velocity v_s "Stribeck velocity";
    parameter TranslationalDamping b_v "Viscous friction";
    Valve3Way valveA(invert=0.0, switching=switching, f_pwm=f_pwm, phase=pwm_phase, delay_open=delay_open,
      delay_close=delay_close,
      p_supply=p_supply, p_atm=p_atm, C=C, b=b_crit, r_lam=r_lam, T=T, R_gas=R_gas) "Cap-side valve";
    Valve3Way valveB(invert=1.0, switching=switching, f_pwm=f_pwm, phase=pwm_phase, delay_open=delay_open,
      delay_close=delay_close,
      p_supply=p_supply, p_atm=p_atm, C=C, b=b_crit, r_lam=r_lam, T=T, R_gas=R_gas) "Rod-side valve (complementary)";
    DoubleActingCylinder cylinder(bore=bore, rod=rod, stroke=stroke, V_dead=V_dead, kappa=kappa, R_gas=R_gas, T=T,
      p_atm=p_atm, F_s=F_s, F_c=F_c, v_s=v_s, b_v=b_v) "One of the n_cyl identical cylinders";
    FlowMultiplier splitA(n=n_cyl) "Cap-side valve flow shared by the cap chambers";
    FlowMultiplier splitB(n=n_cyl) "Rod-side valve flow shared by the rod chambers";
    Linkage linkage(a=a, b=b, phi0=phi0, sgn=sgn, n_cyl=n_cyl, stroke=stroke) "Mounting geometry";
    Real m_drawn(unit="kg", start=0.0, fixed=true) "Air mass that left the supply through both valves since t = 0";
  equation
    valveA.duty = duty;
    valveB.duty = duty;
    // one valve pair per joint (Nelson and Quinn): its flow is shared by the n_cyl identical cylinders
    connect(valveA.port, splitA.port_a);
    connect(splitA.port_b, cylinder.port_a);
    connect(valveB.port, splitB.port_a);
    connect(splitB.port_b, cylinder.port_b);
    linkage.q = q;
    linkage.qd = qd;
    cylinder.x = linkage.x;
    cylinder.v = linkage.v;
    linkage.F = cylinder.F;
    tau = linkage.tau;
    p_a = cylinder.chamberA.p;
    p_b = cylinder.chamberB.p;
    F = cylinder.F;
    x = linkage.x;
    mdot_a = cylinder.chamberA.port.m_flow;
    mdot_b = cylinder.chamberB.port.m_flow;
    V_a = cylinder.chamberA.V;
    V_b = cylinder.chamberB.V;
    // the supply paths' flows feed all n_cyl cylinders of the joint (the valves' flows, before the split)
    der(m_drawn) = valveA.supplyPath.m_flow + valveB.supplyPath.m_flow;
    m_supply = m_drawn;
  end JointActuator;

// BEGIN GENERATED Robot3Actuators (python -m pneumatics_modelica_export.modelica_data; do not edit)
  model Robot3Actuators "The 24 joint actuators of Robot III (generated from robot3.urdf)"
    parameter Real switching(unit="1") = 0.0 "Drive mode: 1 PWM switching, 0 cycle-averaged";
    input Real duty[24](each unit="1") "Cap-side valve duty per joint, q order";
    input Real q[24](each unit="rad") "Joint angles";
    input Real qd[24](each unit="rad/s") "Joint velocities";
    output Real tau[24](each unit="N.m") "Joint torques";
    output Real p_a[24](each unit="Pa") "Cap-chamber pressures";
    output Real p_b[24](each unit="Pa") "Rod-chamber pressures";
    output Real m_supply[24](each unit="kg") "Air drawn from the supply per joint since t = 0";
    JointActuator LF_bcz(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.0, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LF_bcz";
    JointActuator LF_bcy(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.5, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LF_bcy";
    JointActuator LF_bcx(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.0, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LF_bcx";
    JointActuator LF_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=1.847023, sgn=1.0, pwm_phase=0.5, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LF_cf";
    JointActuator LF_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=1.29457, sgn=1.0, pwm_phase=0.0, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LF_ft";
    JointActuator LM_bcy(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.083333333333, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LM_bcy";
    JointActuator LM_bcx(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.583333333333, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LM_bcx";
    JointActuator LM_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=1.422101, sgn=1.0, pwm_phase=0.08333333333299997, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LM_cf";
    JointActuator LM_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=1.719492, sgn=1.0, pwm_phase=0.583333333333, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LM_ft";
    JointActuator LR_bct(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.166666666666, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LR_bct";
    JointActuator LR_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=0.981765, sgn=1.0, pwm_phase=0.6666666666659999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LR_cf";
    JointActuator LR_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=2.159827, sgn=1.0, pwm_phase=0.16666666666599994, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint LR_ft";
    JointActuator RF_bcz(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.249999999999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RF_bcz";
    JointActuator RF_bcy(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.749999999999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RF_bcy";
    JointActuator RF_bcx(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.2499999999989999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RF_bcx";
    JointActuator RF_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=1.847023, sgn=1.0, pwm_phase=0.7499999999989999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RF_cf";
    JointActuator RF_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=1.29457, sgn=1.0, pwm_phase=0.2499999999989999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RF_ft";
    JointActuator RM_bcy(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.333333333332, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RM_bcy";
    JointActuator RM_bcx(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.833333333332, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RM_bcx";
    JointActuator RM_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=1.422101, sgn=1.0, pwm_phase=0.3333333333319999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RM_cf";
    JointActuator RM_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=1.719492, sgn=1.0, pwm_phase=0.8333333333319999, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RM_ft";
    JointActuator RR_bct(n_cyl=1.0, a=0.03, b=0.09, phi0=1.570796, sgn=1.0, pwm_phase=0.41666666666499996, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RR_bct";
    JointActuator RR_cf(n_cyl=2.0, a=0.03, b=0.09, phi0=0.981765, sgn=1.0, pwm_phase=0.916666666665, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RR_cf";
    JointActuator RR_ft(n_cyl=2.0, a=0.03, b=0.09, phi0=2.159827, sgn=1.0, pwm_phase=0.41666666666499985, switching=switching,
      p_supply=790800.0, p_atm=101300.0, T=293.15, kappa=1.4, C=3e-09, delay_open=0.003, delay_close=0.003, f_pwm=50.0, V_dead=3.5e-06, R_gas=287.0, b_crit=0.3, r_lam=0.999, bore=0.01905, rod=0.00635, stroke=0.038, F_s=10.0, F_c=6.0, v_s=0.01, b_v=40.0) "joint RR_ft";
  equation
    LF_bcz.duty = duty[1]; LF_bcz.q = q[1]; LF_bcz.qd = qd[1];
    tau[1] = LF_bcz.tau; p_a[1] = LF_bcz.p_a; p_b[1] = LF_bcz.p_b; m_supply[1] = LF_bcz.m_supply;
    LF_bcy.duty = duty[2]; LF_bcy.q = q[2]; LF_bcy.qd = qd[2];
    tau[2] = LF_bcy.tau; p_a[2] = LF_bcy.p_a; p_b[2] = LF_bcy.p_b; m_supply[2] = LF_bcy.m_supply;
    LF_bcx.duty = duty[3]; LF_bcx.q = q[3]; LF_bcx.qd = qd[3];
    tau[3] = LF_bcx.tau; p_a[3] = LF_bcx.p_a; p_b[3] = LF_bcx.p_b; m_supply[3] = LF_bcx.m_supply;
    LF_cf.duty = duty[4]; LF_cf.q = q[4]; LF_cf.qd = qd[4];
    tau[4] = LF_cf.tau; p_a[4] = LF_cf.p_a; p_b[4] = LF_cf.p_b; m_supply[4] = LF_cf.m_supply;
    LF_ft.duty = duty[5]; LF_ft.q = q[5]; LF_ft.qd = qd[5];
    tau[5] = LF_ft.tau; p_a[5] = LF_ft.p_a; p_b[5] = LF_ft.p_b; m_supply[5] = LF_ft.m_supply;
    LM_bcy.duty = duty[6]; LM_bcy.q = q[6]; LM_bcy.qd = qd[6];
    tau[6] = LM_bcy.tau; p_a[6] = LM_bcy.p_a; p_b[6] = LM_bcy.p_b; m_supply[6] = LM_bcy.m_supply;
    LM_bcx.duty = duty[7]; LM_bcx.q = q[7]; LM_bcx.qd = qd[7];
    tau[7] = LM_bcx.tau; p_a[7] = LM_bcx.p_a; p_b[7] = LM_bcx.p_b; m_supply[7] = LM_bcx.m_supply;
    LM_cf.duty = duty[8]; LM_cf.q = q[8]; LM_cf.qd = qd[8];
    tau[8] = LM_cf.tau; p_a[8] = LM_cf.p_a; p_b[8] = LM_cf.p_b; m_supply[8] = LM_cf.m_supply;
    LM_ft.duty = duty[9]; LM_ft.q = q[9]; LM_ft.qd = qd[9];
    tau[9] = LM_ft.tau; p_a[9] = LM_ft.p_a; p_b[9] = LM_ft.p_b; m_supply[9] = LM_ft.m_supply;
    LR_bct.duty = duty[10]; LR_bct.q = q[10]; LR_bct.qd = qd[10];
    tau[10] = LR_bct.tau; p_a[10] = LR_bct.p_a; p_b[10] = LR_bct.p_b; m_supply[10] = LR_bct.m_supply;
    LR_cf.duty = duty[11]; LR_cf.q = q[11]; LR_cf.qd = qd[11];
    tau[11] = LR_cf.tau; p_a[11] = LR_cf.p_a; p_b[11] = LR_cf.p_b; m_supply[11] = LR_cf.m_supply;
    LR_ft.duty = duty[12]; LR_ft.q = q[12]; LR_ft.qd = qd[12];
    tau[12] = LR_ft.tau; p_a[12] = LR_ft.p_a; p_b[12] = LR_ft.p_b; m_supply[12] = LR_ft.m_supply;
    RF_bcz.duty = duty[13]; RF_bcz.q = q[13]; RF_bcz.qd = qd[13];
    tau[13] = RF_bcz.tau; p_a[13] = RF_bcz.p_a; p_b[13] = RF_bcz.p_b; m_supply[13] = RF_bcz.m_supply;
    RF_bcy.duty = duty[14]; RF_bcy.q = q[14]; RF_bcy.qd = qd[14];
    tau[14] = RF_bcy.tau; p_a[14] = RF_bcy.p_a; p_b[14] = RF_bcy.p_b; m_supply[14] = RF_bcy.m_supply;
    RF_bcx.duty = duty[15]; RF_bcx.q = q[15]; RF_bcx.qd = qd[15];
    tau[15] = RF_bcx.tau; p_a[15] = RF_bcx.p_a; p_b[15] = RF_bcx.p_b; m_supply[15] = RF_bcx.m_supply;
    RF_cf.duty = duty[16]; RF_cf.q = q[16]; RF_cf.qd = qd[16];
    tau[16] = RF_cf.tau; p_a[16] = RF_cf.p_a; p_b[16] = RF_cf.p_b; m_supply[16] = RF_cf.m_supply;
    RF_ft.duty = duty[17]; RF_ft.q = q[17]; RF_ft.qd = qd[17];
    tau[17] = RF_ft.tau; p_a[17] = RF_ft.p_a; p_b[17] = RF_ft.p_b; m_supply[17] = RF_ft.m_supply;
    RM_bcy.duty = duty[18]; RM_bcy.q = q[18]; RM_bcy.qd = qd[18];
    tau[18] = RM_bcy.tau; p_a[18] = RM_bcy.p_a; p_b[18] = RM_bcy.p_b; m_supply[18] = RM_bcy.m_supply;
    RM_bcx.duty = duty[19]; RM_bcx.q = q[19]; RM_bcx.qd = qd[19];
    tau[19] = RM_bcx.tau; p_a[19] = RM_bcx.p_a; p_b[19] = RM_bcx.p_b; m_supply[19] = RM_bcx.m_supply;
    RM_cf.duty = duty[20]; RM_cf.q = q[20]; RM_cf.qd = qd[20];
    tau[20] = RM_cf.tau; p_a[20] = RM_cf.p_a; p_b[20] = RM_cf.p_b; m_supply[20] = RM_cf.m_supply;
    RM_ft.duty = duty[21]; RM_ft.q = q[21]; RM_ft.qd = qd[21];
    tau[21] = RM_ft.tau; p_a[21] = RM_ft.p_a; p_b[21] = RM_ft.p_b; m_supply[21] = RM_ft.m_supply;
    RR_bct.duty = duty[22]; RR_bct.q = q[22]; RR_bct.qd = qd[22];
    tau[22] = RR_bct.tau; p_a[22] = RR_bct.p_a; p_b[22] = RR_bct.p_b; m_supply[22] = RR_bct.m_supply;
    RR_cf.duty = duty[23]; RR_cf.q = q[23]; RR_cf.qd = qd[23];
    tau[23] = RR_cf.tau; p_a[23] = RR_cf.p_a; p_b[23] = RR_cf.p_b; m_supply[23] = RR_cf.m_supply;
    RR_ft.duty = duty[24]; RR_ft.q = q[24]; RR_ft.qd = qd[24];
    tau[24] = RR_ft.tau; p_a[24] = RR_ft.p_a; p_b[24] = RR_ft.p_b; m_supply[24] = RR_ft.m_supply;
  end Robot3Actuators;
// END GENERATED Robot3Actuators
  annotation(Documentation(info="<html>
<p>Pneumatic actuators of the CWRU hexapod Robot III (Nelson and Quinn): each joint has one or two
double-acting cylinders; each cylinder chamber is fed by a 3-way solenoid valve (supply or exhaust); the two
valves of a joint are driven complementary by one duty cycle at 50 Hz PWM (docs/pneumatics.md).</p>
<p>This package is the single source of the pneumatic equations. The export pipeline
(<code>python -m pneumatics_modelica_export</code>) compiles <code>JointActuator</code> with pymoca to CasADi,
causalises it to an explicit ODE, discretises it (fixed-step RK4) and generates static-memory C.
Parameter values are not given here for the component models: they come from the robot description
(controller/description/robot3.urdf); <code>Robot3Actuators</code> below is generated from it.</p>
<p>The language subset is what pymoca 0.12 handles: plain if-expressions (no noEvent/smooth), no
functions inside the package (pymoca names them with dots, which CasADi rejects), connectors with flow
variables.</p></html>"));
end pneumatics_modelica_export;
