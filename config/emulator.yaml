# Emulator scenario "uncertain plant" (the default): the TRUE robot the controller must survive.
#
# The controller believes config/cpm.yaml. This plant differs from it the way the paper says the
# real CPM differs from its SolidWorks/datasheet model (Sec. III and V):
#   * link masses +25 %, link inertias +30 %, every centre of mass shifted by 10 % of its link
#     length along the link (outward), actuator masses +25 %;
#   * the actuators' centre of mass and inertia follow their extension d_i (the nominal model
#     averages them over the stroke);
#   * motor torque constants K -15 %, motor damping B +50 %;
#   * friction the model omits: Coulomb (with a Stribeck breakaway peak) and viscous, in every
#     joint. At the pitch joints 2-4, F_c is at least 10 % of the largest gravity torque the joint
#     carries over the workspace; at the waist at least the elbow's value
#     (tests/emulator/test_plant_scenarios.py computes those torques from the model and checks the rule);
#   * self-locking drives (cpmctl/emulator/self_lock.py, docs/emulator-time.md): the lead screws'
#     nuts (lambda = 9.0 deg below phi = 11 deg: eta_fwd 0.44, eta_back -0.21) and the worm gear
#     (lambda = 3 deg, phi = 5.7 deg) hold any load at 0 V; driven, they lose 1 - eta_fwd of the power;
#   * encoders quantised (2 um of extension, 4096 counts per waist motor revolution, the values of
#     cpm.yaml's encoders section) plus noise, and one control period of transport latency.
# Units SI; joint lists [waist, shoulder, elbow, wrist].
description: "uncertain plant: parameter errors, friction, quantisation, noise, one period latency"

plant:
  model: cpm.yaml              # the nominal model, relative to this file
  link_mass_scale: 1.25
  link_inertia_scale: 1.30
  com_shift_fraction: 0.10     # of d1, a2, a3, a4, along each link's DH x axis (outward)
  actuator_mass_scale: 1.25
  actuator_inertia: varying
  motor_K_scale: 0.85
  motor_B_scale: 1.50
  motor_J_scale: 1.0
  initial_q: [0.0, 0.6, -1.6, 1.0]     # rad
  substeps: 5                          # RK4 steps per 1 ms period: 5 kHz
  end_stop_stiffness: 5.0e+7            # N/m on the extension
  end_stop_damping: 2.0e+4              # N s/m

friction:
  coulomb: [1.5, 4.0, 1.5, 0.3]               # N m
  static: [1.8, 4.8, 1.8, 0.36]               # N m, breakaway (Stribeck peak)
  stribeck_velocity: [0.02, 0.02, 0.02, 0.02] # rad/s
  viscous: [0.5, 2.0, 1.5, 0.5]               # N m s/rad
  stick_velocity: [0.002, 0.0005, 0.0005, 0.001]  # rad/s, tanh regularisation of sign(v)

self_locking:                  # thread friction of the drives; friction_angle 0 = frictionless
  worm_lead_angle: 0.0524      # rad (3 deg), single-start 100:1 worm
  screw_mean_diameter: [0.008, 0.008, 0.008]   # m; lead 4 mm from cpm.yaml's lead_rho -> 9.0 deg
  friction_angle: [0.0995, 0.192, 0.192, 0.192]  # rad: worm mu 0.1 (5.7 deg); ACME nut 11 deg
  worm_stiffness: 5.0e+4       # N m/rad at the waist joint (the stick spring)
  worm_damping: 20.0           # N m s/rad
  screw_stiffness: 2.0e+7      # N/m nut axial stiffness
  screw_damping: 2.0e+4        # N s/m

sensors:
  quantise: true               # steps: cpm.yaml encoders (2 um, 4096 counts per motor rev)
  extension_noise_std: 1.0e-6  # m
  waist_noise_std: 0.0008      # rad at the waist motor shaft (about half a count)
  seed: 1

latency_periods: 1             # a voltage command takes effect one control period late

firmware:
  control_period: 0.001        # s
  watchdog_timeout: 0.05       # s
  status_period: 0.1           # s
  firmware_build: 1
