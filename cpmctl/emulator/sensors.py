"""The encoders of the true robot: what the firmware reads from the plant.

Axis order is the protocol's: 0 the waist MOTOR-shaft angle r_1 q_1 [rad], 1..3 the actuator
extensions d_2, d_3, d_4 [m] (paper Sec. V: the encoders read the d_i of (13)). A reading is the
true value plus Gaussian noise, then quantised like an incremental counter,
``floor(x / step) * step``. Steps default to the nominal model's ``encoders`` section (one
definition of the hardware); a scenario may override them or turn quantisation off.
Deterministic: the noise generator is seeded from the scenario.
"""

from __future__ import annotations

import math

import numpy as np

from cpmctl.config.emulator import EmulatorConfig


def encoder_steps(cfg: EmulatorConfig) -> np.ndarray:
    """(4,) quantisation steps [rad, m, m, m]; zeros when quantisation is off."""
    if not cfg.sensors.quantise:
        return np.zeros(4)
    assert cfg.robot is not None
    s = cfg.sensors
    res = s.extension_resolution or cfg.robot.encoders.extension_resolution
    counts = s.waist_counts_per_rev or cfg.robot.encoders.waist_counts_per_rev
    return np.array([2.0 * math.pi / counts, res, res, res])


class EncoderModel:
    """``read(true_position) -> reading`` for the four axes, with noise and quantisation."""

    def __init__(self, cfg: EmulatorConfig):
        self.steps = encoder_steps(cfg)
        s = cfg.sensors
        self.noise_std = np.array([s.waist_noise_std, s.extension_noise_std, s.extension_noise_std,
                                   s.extension_noise_std])
        self._noisy = bool(np.any(self.noise_std > 0))
        self._rng = np.random.default_rng(s.seed)
        self._out = np.zeros(4)

    def read(self, true_position: np.ndarray) -> np.ndarray:
        """The (4,) reading of ``true_position`` (a view into an internal buffer)."""
        out = self._out
        out[:] = true_position
        if self._noisy:
            out += self.noise_std * self._rng.standard_normal(4)
        for i in range(4):
            step = self.steps[i]
            if step > 0.0:
                out[i] = math.floor(out[i] / step) * step
        return out
