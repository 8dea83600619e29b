# cpmctl controller configuration. SI units throughout (m, rad, V, s).
# Schema: cpmctl/config/controller.py (top level) and cpmctl/config/control.py (paths, controllers).
# `cpmctl config check config/controller.yaml` validates it.

model: cpm.yaml          # the nominal model the controller believes (relative to this file)

# Paths: circles (16)-(19). frame = the circle's axes in the output frame {Y1, Y2, Y3}; it must be
# orthonormal and right-handed (Y_c3 = Y_c1 x Y_c2). NOTE the paper's Fig. 3 caption prints
# Y_c3 = [0 1 0], which is left-handed; the right-handed normal is [0 -1 0] (MODEL_NOTES item 3).
paths:
  paper-fig3:            # vertical circle: robust vs state feedback
    kind: circle
    centre: [0.5, 0.0, 0.0]
    radius: 0.1
    frame:
      Y_c1: [1.0, 0.0, 0.0]
      Y_c2: [0.0, 0.0, 1.0]
      Y_c3: [0.0, -1.0, 0.0]
    psi: 0.0
  paper-fig4:            # horizontal circle: path following vs PID trajectory tracking
    kind: circle
    centre: [0.0, 0.5, 0.1]
    radius: 0.1
    frame:
      Y_c1: [1.0, 0.0, 0.0]
      Y_c2: [0.0, 1.0, 0.0]
      Y_c3: [0.0, 0.0, 1.0]
    psi: 0.0

controllers:
  # Transversal loop, xi = [lam1, lam1', lam2, lam2', lam3, lam3'] (20): cylinder [m], plane [m],
  # pitch [rad] errors and their rates. lam1 = (yc1^2 + yc2^2 - r^2) / (2 r) ~ the radial error [m].
  transversal:
    # K (3x6), shared by state feedback (v_perp = K xi) and the robust law (27). Each channel:
    # lam'' = -450 lam - 45 lam', closed-loop poles -15 and -30 rad/s (all six poles of
    # A_perp + B_perp K: -15, -15, -15, -30, -30, -30), well below the 1 kHz loop and ~50 Hz
    # velocity filter.
    K:
      - [-450.0, -45.0, 0.0, 0.0, 0.0, 0.0]
      - [0.0, 0.0, -450.0, -45.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0, -450.0, -45.0]
    # Robust terms of (27): v_perp = (K + K0) xi + K1 xi/||xi|| (||xi|| >= mu),
    # (K + K0) xi + (K1/mu^2) ||xi|| xi (||xi|| < mu); K2 = K1/mu^2 by construction.
    # Uncertainty bound (Lyapunov redesign, Sec. IV: the robust term must dominate it). Besides the
    # velocity-proportional error (motor B/K ratios +-40 %) and Coulomb/Stribeck joint friction, the
    # CPM's drives self-lock: a nut adds |G_i| (1/eta_fwd - 1) = 1.29 |G_i| when the motion raises the
    # load and |G_i| (1 - eta_back) = 1.22 |G_i| when it lowers it (power screw, lambda 9.0 deg, phi
    # 11 deg; worm 1.9x, but the waist carries no gravity). Through J M^-1 along the paper's circles
    # that is up to 1.5 m/s^2 radial (Fig. 3), 1.7 m/s^2 plane (Fig. 4), 1.6 m/s^2 along the path and
    # 3.4 rad/s^2 in pitch; it flips sign with each joint's velocity and, while a joint sticks, is
    # anywhere within +-cap. K1 (30, 20) already exceeds that bound; what limits the error is the
    # boundary layer: inside it the term is a gain K1 ||xi||/mu^2 <= K1/mu, and the error is about
    # rho / (k + K1/mu) ~ 1.5 / (2000 + 3000) = 0.3 mm, the 0.50 mm peaks measured. mu cannot go
    # below the noise floor of ||xi|| (~0.005, the pitch rate), K1/mu above ~5e3 (switching on noise)
    # nor |s| of K + K0 above 50 rad/s (velocity filter, 24 V): gains alone reach 0.43 mm (measured).
    # So the known part goes into the model (screw_friction below: a physical, documented term) and
    # the robust term keeps the rest: the stick band at reversals and the model's G error, which the
    # nut amplifies 2.3x. With it the gains are stiffened to those limits:
    # K + K0, radial and plane: lam'' = -2400 lam - 71 lam', poles -35.5 +- 33.8j (|s| = 49 rad/s,
    # damping 0.72); pitch: lam'' = -2000 lam - 65 lam', poles -32.5 +- 30.7j (damping 0.73), which
    # halves the pitch error the nut's 3.4 rad/s^2 leaves (0.23 -> 0.11 deg). K1 pushes the radial
    # and plane errors back with up to 34 m/s^2 each (> 1.7, the bound above, 20x); pitch has no K1
    # term (a switching pitch term turned joint friction into stick-slip). mu = 0.007 sits just above
    # the ||xi|| noise floor: secant gain K1/mu = 4860 1/s^2 at ||xi|| = mu (the first design had
    # mu = 0.002, K1/mu = 1e4, and switched on noise).
    robust:
      K0:
        - [-1950.0, -26.0, 0.0, 0.0, 0.0, 0.0]
        - [0.0, 0.0, -1950.0, -26.0, 0.0, 0.0]
        - [0.0, 0.0, 0.0, 0.0, -1550.0, -20.0]
      K1:
        - [-34.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        - [0.0, 0.0, -34.0, 0.0, 0.0, 0.0]
        - [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      mu: 0.007
  # Tangential PI (24) on the arc speed eta_2^2: speed-error poles s^2 + 120 s + 3600 (-60, -60),
  # still 5x below the 50 Hz (314 rad/s) velocity filter. The integral carries the unmodelled
  # along-path drag (motor damping, friction, the nut's uncompensated stick band), several m/s^2;
  # the faster poles (were -40, -40) halve the speed error the nut's reversals leave.
  tangential:
    Kp: 120.0            # 1/s
    Ki: 3600.0           # 1/s^2
    integral_limit: 20.0 # m/s^2, clamp on |Ki * integral|
    speed_ref: 0.1       # m/s, default eta_2^2ref (a run may override it)
  # The drives' thread friction as a known term of the TFL law's model (cpmctl/model/power_screw.py,
  # docs/screw-friction-model.md): tau_f,i = sgn(q_i') |G_i| (1/eta_fwd - 1) raising, (1 - eta_back)
  # lowering, added to C~ q' + G of (15). Nominal drives of the CPM: 4 mm lead on 8 mm mean diameter
  # (lambda = atan(lead / (pi d_m)) = 0.1578 rad), ACME bronze nut mu = 0.19 (phi = atan(0.19 /
  # cos 14.5 deg) = 0.192 rad); 100:1 single-start worm lambda = 0.0524, mu = 0.1 (phi = 0.0995).
  # sgn(q') ~ tanh(q'/v_s), v_s = 0.005 rad/s (0.3 mm/s of extension at l' = 0.06 m/rad, a sixth of
  # the 2 mm/s one-count step of the velocity estimate); a joint that sticks reads q' = 0 and gets no
  # term (the lock holds it). Both Fig. 3 runs use it (one model). enabled: false = the ideal (15).
  screw_friction:
    enabled: true
    lead_angle: [0.0524, 0.1578, 0.1578, 0.1578]       # rad, [waist worm, shoulder, elbow, wrist]
    friction_angle: [0.0995, 0.192, 0.192, 0.192]      # rad
    velocity_scale: 0.005                              # rad/s
  # Independent-joint PID trajectory tracking (baseline, Sec. V), joints waist, shoulder, elbow, wrist.
  pid:
    Kp: [200.0, 1200.0, 940.0, 680.0]      # V/rad
    Ki: [1000.0, 6000.0, 4700.0, 3400.0]   # V/(rad s)
    Kd: [5.0, 30.0, 23.5, 17.0]            # V s/rad
    integral_limit: 6.0                    # V, clamp on |Ki_i * integral_i|
  # When any of these trips, the controller outputs 0 V and reports SINGULAR.
  singularity:
    margin_floor: 1.0e-3     # rcond_1(beta) (PID: of J(q_ref)); ~0.08..0.12 on the paper's circles
    centre_tolerance: 0.005  # m, distance from the circle's axis where pi (19) is undefined
    authority_floor: 0.005   # m/rad, |dl/dq| of an actuator; ~0.055..0.075 on the paper's circles

# =================================================================================================
# The daemon's sections (schema and every default: cpmctl/config/runtime.py). All optional.
# =================================================================================================
loop:
  rate_hz: 1000.0              # control rate
  # Sleep until spin_us before each deadline, then spin (busy-wait) to it. 950 us of a 1 ms period
  # is a busy-wait: measured on a 2-core VM (`cpmctl bench --json`, host_floor), a thread that
  # sleeps wakes 200-600 us late (the vCPU halts and the hypervisor is slow to bring it back), so
  # a 200 us spin gave period_error_us_p99 380-810 us and a busy-wait ~1 us. The loop thread then
  # takes one core; on a PREEMPT_RT machine, or to share a development machine, 200 is enough.
  spin_us: 950.0
  max_consecutive_misses: 20   # FAULT (LOOP_OVERRUN) after this many consecutive missed cycles
  realtime:                    # opt-in; needs LimitRTPRIO / LimitMEMLOCK (systemd/cpmctl.service)
    sched_fifo: false
    priority: 80
    cpus: ""                   # e.g. "1": pin the loop thread; "" leaves the affinity alone
    mlockall: false

estimator:
  velocity_cutoff_hz: 50.0     # first-order low-pass of the finite difference (2 um / 1 ms = 2 mm/s per count)
  stroke_tolerance: 0.001      # m: a reading further outside the stroke is implausible
  max_extension_rate: 0.25     # m/s: a faster change of d_i between samples is implausible
  max_waist_rate: 3.0          # rad/s (joint)

safety:
  stale_cycles: 5              # FAULT (ENCODER_STALE) after this many cycles without fresh encoder data
  joint_limit_tolerance: 0.0   # rad: soft joint limits = cpm.yaml joint_limits widened by this
  stroke_margin: 0.002         # m: soft stroke limits = the stroke shrunk by this
  deviation_limit: 0.010       # m: following error on the transversal error at standstill ...
  deviation_per_speed: 0.05    # s: ... plus this times |speed ref| (15 mm at 100 mm/s)
  deviation_arm_fraction: 0.5  # armed once the error first falls below this fraction of the bound
  approach_timeout: 20.0       # s: the path must come within the bound by then (0 = no limit)
  singularity_margin_floor: 2.0e-3  # rcond_1(beta); above controllers.singularity.margin_floor
  enable_timeout: 0.5          # s: the firmware must report ENABLED this soon after ENABLE
  controlled_stop_time: 0.3    # s: category-1 faults hold the pose this long, then 0 V + DISABLE
  max_path_speed: 0.2          # m/s: the largest |speed| a start may ask
  max_bus_errors: 1            # CAN bus errors before FAULT (BUS_ERROR)

hold:                          # joint servo of HOLD / JOG: computed torque on the nominal model
  natural_frequency: [20.0, 20.0, 20.0, 20.0]   # rad/s per joint
  damping_ratio: 1.0
  integral_rate: 4.0           # 1/s (ki = w^2 * this); removes friction / model-error offsets
  integral_limit: 0.02         # rad: clamp on |integral_rate * int(e) dt|

jog:
  max_joint_velocity: [0.3, 0.3, 0.3, 0.5]   # rad/s, waist, shoulder, elbow, wrist
  max_cartesian_velocity: 0.05 # m/s of the wrist point
  lease: 0.2                   # s: a jog lapses to HOLD unless renewed within this (<= 0.2)
  max_lead: 0.05               # rad: the jog reference never runs further ahead of the arm

stop:                          # controlled stop (cpmctl stop, SIGTERM)
  deceleration: 0.25           # m/s^2 along the path
  settle_speed: 0.003          # m/s: HOLD once the ramp is at 0 and the speed is below this
  timeout: 3.0                 # s: HOLD anyway this long after the ramp ended

transport:                     # overridable: cpmctl daemon --transport --port --can-interface --can-channel
  kind: serial                 # serial | can
  port: /dev/ttyUSB0           # serial device or pyserial URL
  baudrate: 2000000
  can_interface: socketcan     # any python-can interface: socketcan, slcan, ...
  can_channel: can0
  can_bitrate: 1000000
  handshake_timeout: 2.0       # s: version answer and first encoder frame
  watchdog_timeout: 0.05       # s: the firmware's watchdog, set at start-up

socket:
  path: /run/cpmctl/control.sock   # Unix socket, mode 0660 (systemd RuntimeDirectory=cpmctl); --socket overrides

state_dir: /var/lib/cpmctl     # flight-recorder dumps (flight/) and telemetry (systemd StateDirectory=cpmctl)

telemetry:
  enabled: false
  directory: ""                # "" = <state_dir>/telemetry
  formats: csv                 # csv and/or mcap (mcap needs the optional package)
  decimation: 1
  queue_size: 4096

recorder:                      # flight recorder, dumped on every fault
  enabled: true
  seconds: 5.0
