# cpmctl controller configuration. SI units throughout (m, rad, V, s).
# Schema: cpmctl/config/controller.py (top level) and cpmctl/config/control.py (paths, controllers).
# `cpmctl config check config/controller.yaml` validates it.

model: cpm.yaml          # the nominal model the controller believes (relative to this file)

# Paths: circles (16)-(19) (`kind: circle`) or ellipses (`kind: ellipse`, `semi_axes: [a, b]` in
# place of `radius`; the kinds: cpmctl/paths/registry.py). frame = the path's axes in the output
# frame {Y1, Y2, Y3}; it must be orthonormal and right-handed (Y_c3 = Y_c1 x Y_c2). NOTE the
# paper's Fig. 3 caption prints Y_c3 = [0 1 0], which is left-handed; the right-handed normal is
# [0 -1 0] (docs/paper-corrections.md#fig-3-frame).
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
  # An ellipse in the Fig. 3 plane (cpmctl/paths/ellipse.py): a = 130 mm along Y_c1, b = 100 mm
  # along Y_c2; its pi is the arc length, so speeds stay m/s along the path. (The default path is
  # the first entry; this name sorts after paper-fig3, so a copy dumped with sorted keys keeps it.)
  vertical-ellipse:
    kind: ellipse
    centre: [0.5, 0.0, 0.0]
    semi_axes: [0.13, 0.1]
    frame:
      Y_c1: [1.0, 0.0, 0.0]
      Y_c2: [0.0, 0.0, 1.0]
      Y_c3: [0.0, -1.0, 0.0]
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
  # the 2 mm/s one-count step of the velocity estimate). direction: blended keys sgn on the measured
  # q' while a joint slides and, while it sticks (q' ~ 0, at each reversal), on the commanded
  # q'_c = J_phi^-1 e_1 eta_2^2ref, the path's joint motion at the reference speed: static friction
  # opposes the motion about to start, so the law supplies the new direction's break-away friction
  # instead of 0 (measured: the term is 0 until the lock gives). Both Fig. 3 runs use it (one
  # model). enabled: false = the ideal (15).
  screw_friction:
    enabled: true
    lead_angle: [0.0524, 0.1578, 0.1578, 0.1578]       # rad, [waist worm, shoulder, elbow, wrist]
    friction_angle: [0.0995, 0.192, 0.192, 0.192]      # rad
    velocity_scale: 0.005                              # rad/s
    direction: blended                                 # measured | blended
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
  # ... but only while a mode drives the motors (HOLD, JOG, PATH, TRAJECTORY, STOPPING, and a
  # controlled-stop fault still holding). While nothing is commanded (DISABLED, FAULT at 0 V) the
  # loop spins idle_spin_us: a late wake-up then costs nothing (0 V is being sent and the
  # firmware's 50 ms watchdog is 50 periods away), while a 950 us busy-wait takes >= 95 % of a
  # core of a small controller computer for nothing. Measured with `cpmctl bench --only soak`'s
  # harness over serial, 2 runs each, on the 2-core VM while 7 other jobs loaded it (load ~7, so
  # a spinning loop got only a share of a core): daemon CPU while DISABLED/FAULT 10-11 % with
  # idle_spin_us 0 against 20-27 % with 950 (the spin wanted all of it); the sleeping cycles'
  # period error p50 120-190 us (spinning: 1-15 us), harmless at 0 V. `status` books the two
  # kinds of cycles apart (loop.spinning, loop.sleeping); the soak judges the spinning ones.
  idle_spin_us: 0.0
  # The busy-wait runs in compiled code without the GIL (cpmctl/runtime/spin.py), so the control
  # socket's thread answers `status` between cycles at full speed instead of trading the GIL
  # with the spinning loop every 50 us; it starts no new work in the last quiet_us before each
  # deadline, so the cycle does not begin by waiting for the GIL (docs/realtime.md, "The GIL").
  # 300 us is three times what one status request costs that thread on the 2-core VM (~100 us of
  # CPU: the status dict ~57 us + its JSON ~42 us, medians on the loaded VM); the rest of each
  # period after the cycle (~550 us) is the socket's.
  gil_free_spin: true
  quiet_us: 300.0
  # LOOP_OVERRUN protects against a loop that can no longer keep its rate (a cycle that takes
  # longer than the period, again and again). It counts consecutive CYCLES that missed a
  # deadline, each once however many periods it skipped: one 100 ms host stall is one late wake,
  # not 100 overruns (a stall longer than transport.watchdog_timeout trips the firmware's
  # watchdog: 0 V, latched WATCHDOG). A late cycle skips the next deadline, so a run of them is
  # the loop at half its rate or less. What that costs, derived: every law and the velocity
  # filter use the measured dt (the filter is the exact first-order discretisation, stable for
  # any dt), so a slower loop adds only the sample-and-hold lag w T / 2: 0.02 rad (1.1 deg) at
  # the hold servo's 20 rad/s and 500 Hz, 0.1 rad at 100 Hz. The outcome is judged meanwhile by
  # the following-error, stall and path-deviation checks. 100 late cycles in a row is >= 200 ms
  # at <= 500 Hz: a computer that cannot do the job, not a hiccup. (20, the earlier value, was hit
  # on the 2-core VM by a 40 ms slow spell over slcan while the arm followed Fig. 3 to 0.39 mm.)
  # Checked only while a mode drives the motors.
  max_consecutive_misses: 100
  # Where and how the loop thread runs (docs/realtime.md). The loop thread takes the LAST CPU this
  # process may use and the daemon's other threads (the control socket) move off it; at nice -10
  # nothing of normal priority takes that CPU from it while it works. `cpmctl emulator` takes the
  # FIRST CPU (it stands for firmware on its own microcontroller), so on a 2-core development
  # machine the two never share a CPU. A refusal (no CAP_SYS_NICE / LimitNICE) is a warning in the
  # log and in `status` (realtime.warnings), never an error. SCHED_FIFO (sched_fifo: true) is for a
  # PREEMPT_RT machine with the loop's CPU isolated (isolcpus=): with the busy-wait above, a FIFO
  # thread would hold its CPU against the kernel's own per-CPU work.
  realtime:                    # needs LimitNICE (and LimitRTPRIO / LimitMEMLOCK for FIFO, mlockall)
    sched_fifo: false
    priority: 80               # SCHED_FIFO priority, if sched_fifo
    nice: -10                  # the loop thread's nice level (normal scheduling)
    cpus: last                 # "1", "2,3", "0-3", "first", "last"; "" leaves the affinity alone
    mlockall: false

estimator:
  velocity_cutoff_hz: 50.0     # first-order low-pass of the finite difference (2 um / 1 ms = 2 mm/s per count)
  stroke_tolerance: 0.001      # m: a reading further outside the stroke is implausible
  # The rate checks reject a reading the arm cannot produce (an encoder glitch, a miscount, a bad
  # frame that passed the CRC) before it enters q and is differentiated into a voltage kick. They
  # must sit ABOVE every real motion: the no-load top speed at the 24 V voltage_limit (motor
  # equations (13), K V / B) is 0.102 m/s of extension and 4.8 rad/s at the waist; x2.5 covers a
  # gravity load that helps (<= 1.6 V of 24) and the model's uncertainty (B / K up to 40 % off).
  # The loader refuses values outside 2..20 x the top speed. The rate uses the real time between
  # the WRITES of the commands the two samples answer, so a stall of the daemon does not inflate
  # it; but the firmware samples when a command ARRIVES, and the delay between write and arrival
  # varies with the link: on the emulator's pty, with the emulator process scheduled on a 2-core
  # host, an idle-machine soak (`cpmctl bench --only soak`) read 0.285 m/s at the elbow during
  # normal motion (2.8 x the top speed, a sample ~3 periods later than its write). So x5: a
  # glitch worth catching (a miscount, a bad frame) is >= 0.5 mm in one 1 ms sample. The schema
  # default (cpmctl/config/runtime.py) keeps the strict x2.5, which the tests exercise.
  max_extension_rate: 0.5      # m/s (~5 x 0.102): 0.5 mm per 1 ms sample
  max_waist_rate: 24.0         # rad/s, joint (5 x 4.8)

safety:
  # Encoder data older than stale_timeout is ENCODER_STALE (0 V, latched) while a mode drives the
  # motors; while DISABLED it only makes the daemon NOT READY (status.not_ready; start, jog and hold
  # refused) and clears with the next fresh sample. The age counts at most one period per cycle:
  # a gap the daemon's own loop caused (a cycle `now` more than a period after the previous one;
  # nothing was sent, so nothing could be answered) is not blamed on the encoder. Why 20 ms:
  # - below the firmware watchdog (transport.watchdog_timeout, 50 ms), which guards the other
  #   direction (host silent): a dead encoder link must stop the arm no later than a dead host
  #   would (the config loader refuses stale_timeout >= watchdog_timeout);
  # - driving blind at the actuators' top speed at 24 V (K V / B = 0.10 m/s of extension, 4.8
  #   rad/s at the waist) for 20 ms moves an extension 2 mm, the waist 0.1 rad: the soft limits'
  #   2 mm stroke margin still holds;
  # - well above this VM's frequent 2-5 ms losses of a core (tools: stall-probe), which are
  #   not-ready blips, never faults, while idle.
  stale_timeout: 0.02          # s, at top speed
  # ... and longer while the motors are driven slowly. Blind, a joint moves no faster than its
  # motor's steady state at the voltage still applied (B d' = K u: a fraction |u| / 24 V of the
  # top speed) or than it already moved. At the largest such fraction f over the joints the bound
  # is stale_timeout / f, so the blind travel is never more than the 2 mm above; capped at 45 ms,
  # below the 50 ms watchdog (the loader refuses more). Following a paper path (f ~0.1-0.3) that
  # is 45 ms: this VM takes a single core away for up to ~25 ms now and then (stall-probe: cpu0
  # max 22.5 ms, cpu1 23.7 ms in 120 s idle), and when that core is the emulator's, the
  # firmware it stands for falls silent for that long, a stall the real MCU never has.
  stale_timeout_max: 0.045     # s
  joint_limit_tolerance: 0.0   # rad: soft joint limits = cpm.yaml joint_limits widened by this
  stroke_margin: 0.002         # m: soft stroke limits = the stroke shrunk by this
  deviation_limit: 0.010       # m: following error on the transversal error at standstill ...
  deviation_per_speed: 0.05    # s: ... plus this times |speed ref| (15 mm at 100 mm/s)
  deviation_arm_fraction: 0.5  # armed once the error first falls below this fraction of the bound
  approach_timeout: 20.0       # s: the path must come within the bound by then (0 = no limit)
  singularity_margin_floor: 2.0e-3  # rcond_1(beta); above controllers.singularity.margin_floor
  # Following error (HOLD, JOG, TRAJECTORY) and stall (every mode that drives the motors), in joint
  # space; both FAULT at 0 V at once (FOLLOWING_ERROR, STALL), naming the joint.
  # |q_ref - q| <= following_error_min + following_error_per_speed |q'_ref| (LinuxCNC min_ferror,
  # ferror). In lock-step on the default plant, normal HOLD/JOG/PID motion peaks at 0.69 of this
  # bound (a jog at 0.3 rad/s); a frozen encoder drives it to jog.max_lead and beyond.
  following_error_min: 0.02    # rad
  following_error_per_speed: 0.1   # s: 50 mrad at the 0.3 rad/s jog (= jog.max_lead)
  # STALL: |u - u_g| >= stall_voltage (u_g = A^-1 G, the gravity-hold voltage, <= 1.6 V in
  # cpm.yaml) with |q'| < stall_speed for stall_time. 6 V beyond the hold voltage moves a free
  # actuator at ~25 mm/s (K u / B), 0.2-0.7 rad/s of joint: 10-35 x stall_speed, so a moving joint
  # never looks stalled; normal runs reach a stall timer of 6 ms (25 x below stall_time). At 24 V
  # for 0.15 s + the velocity filter, the shoulder travels < 0.1 rad before 0 V.
  stall_voltage: 6.0           # V
  stall_speed: 0.02            # rad/s
  stall_time: 0.15             # s
  enable_timeout: 0.5          # s: the firmware must report ENABLED this soon after ENABLE
  controlled_stop_time: 0.3    # s: category-1 faults hold the pose this long, then 0 V + DISABLE (<= 10 / hold w)
  max_path_speed: 0.2          # m/s: the largest |speed| a start may ask
  max_bus_errors: 1            # CAN bus errors before FAULT (BUS_ERROR)

hold:                          # joint servo of HOLD / JOG: computed torque on the nominal model
  natural_frequency: [20.0, 20.0, 20.0, 20.0]   # rad/s per joint
  damping_ratio: 1.0
  integral_rate: 4.0           # 1/s (ki = w^2 * this); removes friction / model-error offsets
  integral_limit: 0.02         # rad: clamp on |integral_rate * int(e) dt|

jog:
  # rad/s, waist, shoulder, elbow, wrist; each <= the joint's top speed at the voltage limit where
  # it is slowest (4.8, 0.68, 0.85, 1.27 rad/s from cpm.yaml; the loader checks it)
  max_joint_velocity: [0.3, 0.3, 0.3, 0.5]
  max_cartesian_velocity: 0.05 # m/s of the wrist point
  lease: 0.2                   # s: a jog lapses to HOLD unless renewed within this (<= 0.2)
  max_lead: 0.05               # rad: the jog reference never runs further ahead of the arm (the
                               # following-error bound at the full 0.3 rad/s jog speed; a frozen
                               # encoder is caught by the stall check: safety.stall_*)

stop:                          # controlled stop (cpmctl stop, SIGTERM)
  deceleration: 0.25           # m/s^2 along the path
  settle_speed: 0.003          # m/s: HOLD once the ramp is at 0 and the speed is below this
  timeout: 3.0                 # s: HOLD anyway this long after the ramp ended

approach:                      # approach governor (docs/approach.md): a path start with the wrist
                               # farther than capture_distance from the path first moves the arm in
                               # joint space to the nearest path point, then path following takes over
  capture_distance: 0.005      # m: closer than this, the path law starts at once. Its own transient
                               # (stiff K + K0, the speed PI to 100 mm/s) peaks, in lock-step, at
                               # 112-129 mm/s of wrist speed from 5 mm off, 162-202 from 10 mm and
                               # 227 mm/s with 109 saturated cycles from the Fig. 3 start (22 mm);
                               # from the rest pose to Fig. 4 (640 mm): 2.64 rad/s at the waist
  max_wrist_speed: 0.15        # m/s of the wrist point, planned (tracking adds a few %)
  max_joint_velocity: [0.5, 0.5, 0.5, 0.5]        # rad/s: 1/48 of the waist plausibility bound
                               # (24 rad/s); an actuator moves |dl/dq| <= ~0.075 m/rad, so 0.5 rad/s
                               # is <= ~0.04 m/s of extension, 1/12 of its 0.5 m/s bound
  max_joint_acceleration: [1.0, 1.0, 1.0, 1.0]    # rad/s^2: 0.5 rad/s reached in ~0.8 s of blend
  handover_distance: 0.002     # m: path following takes over once the wrist is this close to the path
                               # (< capture_distance: the law then starts as from a near start)
  settle_timeout: 1.0          # s: ... or this long after the move's reference ended if within
                               # capture_distance; farther is an APPROACH_TIMEOUT fault (controlled stop)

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
  # Bounds that keep stop / estop reachable whatever a client does (docs/control-socket.md):
  max_clients: 64              # open connections; a new one sheds the oldest idle one
  max_line: 4096               # bytes per request line (a real request is < 200)
  max_brackets: 16             # '[' + '{' per line, outside strings: the nesting bound
  max_digits: 20               # longest digit run per line (17 significant digits make any double)
  max_output: 262144           # bytes of replies queued for a client that does not read; then dropped
  client_rate: 100.0           # requests/s per connection (a faster client is read later, not refused)
  client_burst: 50.0
  cpu_share: 0.02              # of one core for the socket thread (its GIL share); exact stop / estop exempt
  cpu_burst: 0.02              # s of CPU it may spend ahead of that
  reply_timeout: 0.5           # s: a command the loop has not taken by then is dropped, and the reply says so
  heartbeat_timeout: 1.0       # s: socket thread silent this long -> no WATCHDOG=1, controlled stop, exit 1

state_dir: /var/lib/cpmctl     # flight-recorder dumps (flight/) and telemetry (systemd StateDirectory=cpmctl)

telemetry:
  enabled: false
  directory: ""                # "" = <state_dir>/telemetry
  formats: csv                 # csv and/or mcap (mcap needs the optional package)
  decimation: 1
  queue_size: 4096
  max_file_bytes: 1073741824   # rotate a file at 1 GiB (one older kept); CSV at 1 kHz is ~1.4 GB an hour

recorder:                      # flight recorder, dumped on every fault
  enabled: true
  seconds: 5.0
