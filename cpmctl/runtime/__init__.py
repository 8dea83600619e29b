"""The controller daemon's runtime: the fixed-rate loop, estimator, modes, supervisor, jog, the
one-cycle Controller, the control socket and the daemon (plus the ops components: sd_notify,
real-time scheduling, loop statistics, the cycle record, flight recorder and telemetry)."""
