"""What the simulated F/T sensor adds to the contact wrench it reports: a constant bias and
white noise on the force, as a real sensor's offset and noise. No ROS here.

The ``ric_sim`` node and ``ric run --transport inproc`` both write the wrench through
:meth:`FtOutput.wrench`, so both report the same readings.
"""

from __future__ import annotations

import numpy as np

ZERO_TORQUE = (0.0, 0.0, 0.0)


class FtOutput:
    """The reading of the sensor for a contact force.

    Args:
        bias: (6,) constant added: force [N] then torque [Nm], in the wrench's frame.
        noise_std: standard deviation of the white noise on each force component [N].
        seed: the noise of the reading at stamp t is drawn from a generator seeded with
            (seed, t): the same stamp always reads the same (a re-sent state, a reset run,
            the in-process run).
    """

    def __init__(self, bias=(0.0,) * 6, noise_std: float = 0.0, seed: int = 0) -> None:
        self.bias = np.asarray(bias, float)
        if self.bias.shape != (6,) or not np.all(np.isfinite(self.bias)):
            raise ValueError(f"ft.bias needs 6 finite values, got {bias!r}")
        self.noise_std = float(noise_std)
        self.seed = int(seed)
        self.plain = not np.count_nonzero(self.bias) and self.noise_std == 0.0

    def wrench(
        self, stamp_ns: int, force: np.ndarray, torque=ZERO_TORQUE
    ) -> tuple[np.ndarray, tuple]:
        """(force (3,) [N], torque (3,) [Nm]) reported for the contact wrench ``force``
        (3,), ``torque`` (3,) at ``stamp_ns``."""
        if self.plain:  # the default: the contact wrench itself, bit for bit
            return force, torque
        f = force + self.bias[:3]
        if self.noise_std > 0.0:
            rng = np.random.default_rng((self.seed, stamp_ns))
            f = f + rng.normal(0.0, self.noise_std, 3)
        return f, torque + self.bias[3:]


def ft_output(p: dict) -> FtOutput:
    """The simulator's F/T output from its parameters ``ft.bias``, ``ft.noise_std``,
    ``ft.seed``."""
    return FtOutput(p["ft.bias"], p["ft.noise_std"], p["ft.seed"])
