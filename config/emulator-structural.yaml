# Emulator scenario "structural plant": config/emulator.yaml's uncertain plant on the independent
# pinocchio engine (cpmctl/emulator/engine_pinocchio.py), plus the structure the model (15) leaves
# out entirely (docs/plant-engines.md derives each default):
#   * armature resistance R and inductance L: the current, hence the torque, lags the PWM voltage
#     by L/R = 1 ms; back-EMF K_t theta_m' acts as a voltage (K_t = K R, K from the plant section);
#   * 0.3 deg of backlash in the waist worm gear (mesh stiffness 1e4 N m/rad at the joint) and
#     30 um of axial play in each lead-screw nut, with screw + nut + rod 2e7 N/m in series;
#     the encoders sit on the MOTOR side of both (motor-shaft encoders), as on the CPM;
#   * the amplifier's 12-bit PWM over +-24 V (11.7 mV steps) and a 0.2 V dead band;
#   * no self_locking section: the default, the CPM's self-locking worm and ACME screws; the lock
#     sits on the motor side, in series behind the play and the compliance (docs/plant-engines.md).
# The actuators' housings and rods are bodies of their own (their rotation and sliding included).

description: "structural plant: the uncertain plant on the pinocchio engine, with motor L/R, backlash, nut play, compliance, PWM"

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
  engine: pinocchio

friction:
  coulomb: [1.5, 4.0, 1.5, 0.3]               # N m
  static: [1.8, 4.8, 1.8, 0.36]               # N m, breakaway (Stribeck peak)
  stribeck_velocity: [0.02, 0.02, 0.02, 0.02] # rad/s
  viscous: [0.5, 2.0, 1.5, 0.5]               # N m s/rad
  stick_velocity: [0.002, 0.0005, 0.0005, 0.001]  # rad/s, tanh regularisation of sign(v)

structure:
  motor_resistance: [2.0, 2.0, 2.0, 2.0]       # ohm (24 V / 2 ohm = 12 A stall)
  motor_inductance: [2.0e-3, 2.0e-3, 2.0e-3, 2.0e-3]  # H: L/R = 1 ms
  waist_backlash: 0.005236                     # rad at the joint (0.3 deg)
  worm_stiffness: 1.0e+4                       # N m/rad at the joint
  worm_damping: 10.0                           # N m s/rad in contact (damping ratio ~0.1)
  nut_play: [3.0e-5, 3.0e-5, 3.0e-5]           # m, total
  screw_stiffness: [2.0e+7, 2.0e+7, 1.0e+7]    # N/m, screw + nut + rod in series (the wrist's is smaller)
  screw_damping: [5.0e+3, 5.0e+3, 1.0e+3]      # N s/m in contact (damping ratio 0.1-0.2)
  pwm_step: 0.0117                             # V: 12 bits over +-24 V
  pwm_dead_band: 0.2                           # V
  waist_encoder: motor                         # the motor-shaft encoder, before the worm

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
