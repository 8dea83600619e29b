# Nominal model of the Clearpath Manipulator (CPM): what the controller BELIEVES.
#
# Units: SI throughout (m, rad, kg, kg m^2, N, V, s). Angles are radians; degrees in comments
# are for reading only.
#
# ASSUMPTIONS. The paper publishes no numbers, and the real CPM's values are not known to us.
# Every value below is a plausible assumption for a 0.8 m-reach, 24 V, lead-screw-actuated arm,
# chosen so that both experiment circles of the paper (vertical, centre [0.5, 0, 0] m; horizontal,
# centre [0, 0.5, 0.1] m; r = 0.1 m) are reachable at 0.1 m/s inside the voltage limit, clear of
# the elbow singularity, the actuator stroke ends and the actuator geometry singularities
# (tests/model/test_model_workspace.py proves it). Replace them with measured values on a real robot.
#
# Frames: standard Denavit-Hartenberg, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) with
# (d, a, alpha) = (d1, 0, +pi/2), (0, a2, 0), (0, a3, 0), (0, a4, 0); base z up. Frame i sits at
# the distal end of link i; link data below is in that frame.
description: "CPM nominal model (assumed values, see header)"

geometry:
  d1: 0.20     # shoulder axis height [m]
  a2: 0.40     # shoulder -> elbow [m]
  a3: 0.40     # elbow -> wrist [m]; the wrist is the output point of h(q)
  a4: 0.10     # wrist -> tool [m]

gravity: 9.80665

# Link bodies WITHOUT their actuators (the actuators' mass is listed under actuators: and is
# averaged over the stroke into the parent link for this nominal model, as the paper does).
links:
  turret:          # link 1; frame 1 at the shoulder, y1 points up
    mass: 4.0
    com: [0.0, -0.10, 0.0]
    inertia: [[0.0197, 0.0, 0.0], [0.0, 0.0128, 0.0], [0.0, 0.0, 0.0197]]
  upper_arm:       # link 2; frame 2 at the elbow, x2 along the arm
    mass: 2.5
    com: [-0.20, 0.0, 0.0]
    inertia: [[0.0020, 0.0, 0.0], [0.0, 0.0340, 0.0], [0.0, 0.0, 0.0340]]
  forearm:         # link 3; frame 3 at the wrist
    mass: 1.8
    com: [-0.20, 0.0, 0.0]
    inertia: [[0.0012, 0.0, 0.0], [0.0, 0.0245, 0.0], [0.0, 0.0, 0.0245]]
  end_effector:    # link 4; frame 4 at the tool
    mass: 0.6
    com: [-0.05, 0.0, 0.0]
    inertia: [[0.0003, 0.0, 0.0], [0.0, 0.0008, 0.0], [0.0, 0.0, 0.0008]]

# Linear actuators, (14): d = sqrt(a^2 + h^2 - 2 a h cos(q + beta)) - L.
# The housing pivots on the parent link at distance h from the joint axis, in direction
# housing_angle of the parent's DH frame; the rod end is pinned on the driven link at distance a,
# in direction beta + housing_angle of the driven link's frame.
actuators:
  shoulder:        # drives q2; housing on the turret, below the shoulder
    a: 0.15
    h: 0.25
    beta: 0.959931         # 55 deg
    L: 0.1949
    stroke: [0.005, 0.168]
    housing_angle: -1.570796   # -90 deg
    housing_mass: 1.2
    rod_mass: 0.3
  elbow:           # drives q3; housing along the upper arm
    a: 0.12
    h: 0.20
    beta: 3.141593         # 180 deg
    L: 0.1330
    stroke: [0.005, 0.158]
    housing_angle: 2.967060    # 170 deg
    housing_mass: 0.9
    rod_mass: 0.2
  wrist:           # drives q4; housing along the forearm
    a: 0.08
    h: 0.15
    beta: 0.523599         # 30 deg
    L: 0.1200
    stroke: [0.005, 0.102]
    housing_angle: 3.316126    # 190 deg
    housing_mass: 0.5
    rod_mass: 0.1

# Motors, (13). Waist: a 24 V DC motor through a 100:1 worm gear, in motor-shaft units.
# Linear actuators: 24 V motor, 5:1 gearbox, 4 mm lead screw (rho = 2 pi / 0.004 m), with J_m
# and B referred to the extension d as (13) prints them: J_m = J_rotor r rho, B = b r rho, where
# J_rotor = 1e-5 kg m^2 and b = 4.5e-4 N m s/rad (back-EMF K_t K_e / R plus bearing drag).
motors:
  waist:
    gear_ratio: 100.0
    J_m: 2.0e-5        # kg m^2
    B: 1.25e-3         # N m s/rad
    K: 0.025           # N m/V
  shoulder:
    gear_ratio: 5.0
    lead_rho: 1570.796
    J_m: 0.07854       # kg m
    B: 3.534           # N s
    K: 0.015           # N m/V
  elbow:
    gear_ratio: 5.0
    lead_rho: 1570.796
    J_m: 0.07854
    B: 3.534
    K: 0.015
  wrist:
    gear_ratio: 5.0
    lead_rho: 1570.796
    J_m: 0.07854
    B: 3.534
    K: 0.015

joint_limits:          # [min, max] rad
  waist: [-2.617994, 2.617994]      # +-150 deg
  shoulder: [0.0, 1.221730]         # 0 .. 70 deg
  elbow: [-2.356194, -0.959931]     # -135 .. -55 deg (elbow-up branch, q3 < 0)
  wrist: [0.523599, 1.919862]       # 30 .. 110 deg

encoders:
  extension_resolution: 2.0e-6      # m per count, linear actuators
  waist_counts_per_rev: 4096        # per waist MOTOR revolution

voltage_limit: 24.0                 # V, PWM amplifier saturation
