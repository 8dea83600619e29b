# Emulator scenario "nominal plant": the true plant EQUALS the nominal model of cpm.yaml.
#
# For checking the control law alone: actuator inertia averaged over the stroke (as the
# nominal model does), every scale 1, no friction, no encoder quantisation or noise, no
# latency, and frictionless (back-drivable) drives: the model's ideal transmission (13), so a
# disabled arm sinks under gravity here, unlike on the real CPM. With this plant the emulator's M, C~ q' + G and A are the controller's own
# (tests/test_plant_model_agreement.py). Units SI; joint lists [waist, shoulder, elbow, wrist].
description: "nominal plant: identical to cpm.yaml, no friction, noise or latency"

plant:
  model: cpm.yaml
  link_mass_scale: 1.0
  link_inertia_scale: 1.0
  com_shift_fraction: 0.0
  actuator_mass_scale: 1.0
  actuator_inertia: averaged
  motor_K_scale: 1.0
  motor_B_scale: 1.0
  motor_J_scale: 1.0
  initial_q: [0.0, 0.6, -1.6, 1.0]     # rad
  substeps: 5                          # RK4 steps per 1 ms period: 5 kHz

friction:
  coulomb: [0.0, 0.0, 0.0, 0.0]              # N m
  static: [0.0, 0.0, 0.0, 0.0]               # N m
  stribeck_velocity: [0.01, 0.01, 0.01, 0.01]  # rad/s (unused without friction)
  viscous: [0.0, 0.0, 0.0, 0.0]              # N m s/rad
  stick_velocity: [0.001, 0.001, 0.001, 0.001] # rad/s (unused without friction)

self_locking:
  friction_angle: [0.0, 0.0, 0.0, 0.0]       # rad: no thread friction (the model has none)

sensors:
  quantise: false
  extension_noise_std: 0.0
  waist_noise_std: 0.0

latency_periods: 0

firmware:
  control_period: 0.001     # s
  watchdog_timeout: 0.05    # s
  status_period: 0.1        # s
