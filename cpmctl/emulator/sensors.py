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


NOISE_BLOCK = 1024  # readings' worth of noise drawn from the generator at a time


class EncoderModel:
    """``read(true_position) -> reading`` for the four axes, with noise and quantisation."""

    def __init__(self, cfg: EmulatorConfig):
        self.steps = [float(x) for x in encoder_steps(cfg)]
        s = cfg.sensors
        self.noise_std = [s.waist_noise_std, s.extension_noise_std, s.extension_noise_std, s.extension_noise_std]
        self._noisy = any(x > 0 for x in self.noise_std)
        self._rng = np.random.default_rng(s.seed)
        self._noise: list[list[float]] = []
        self._next = 0

    def _draw(self) -> list[float]:
        if self._next >= len(self._noise):
            block = self._rng.standard_normal((NOISE_BLOCK, 4)) * np.array(self.noise_std)
            self._noise = block.tolist()
            self._next = 0
        row = self._noise[self._next]
        self._next += 1
        return row

    def read(self, true_position) -> list[float]:
        """The reading (4 floats) of ``true_position`` (4,): waist motor angle [rad], d_2..d_4 [m]."""
        out = [float(x) for x in true_position]
        if self._noisy:
            noise = self._draw()
            for i in range(4):
                out[i] += noise[i]
        for i in range(4):
            step = self.steps[i]
            if step > 0.0:
                out[i] = math.floor(out[i] / step) * step
        return out
