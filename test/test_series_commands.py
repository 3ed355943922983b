"""The command series of a run: stamped commands where the controller sends them
(command_interface joint_state), else (forward_effort, whose Float64MultiArray carries no
stamp) the torque it sent, the first part of /ric_controller/torques, stamped with the
state it answers; the stability verdict is judged on it either way."""

import numpy as np

from ric_bringup.analysis.metrics import torque_stability
from ric_bringup.record.monitor import series_from_records

NAMES = ["joint1", "joint2"]
PARTS = [f"{p}.{j}" for p in ("tau", "tau_effector", "tau_comp", "tau_joint") for j in NAMES]


def torques(stamps_ns, tau):
    """Rows of /ric_controller/torques: (stamp, names, [tau, tau_effector, tau_comp,
    tau_joint]) with the parts set apart from tau so a mix-up shows."""
    return [(s, PARTS, [*t, *(t + 1.0), *(t + 2.0), *(t + 3.0)]) for s, t in zip(stamps_ns, tau)]


def test_without_stamped_commands_the_sent_torque_is_the_command_series():
    stamps = np.arange(1, 201) * 2_000_000  # 500 Hz
    tau = np.column_stack([np.sin(stamps * 1e-9), np.cos(stamps * 1e-9)])
    s = series_from_records([], [], [], torques(stamps, tau), [], {})
    np.testing.assert_array_equal(s["cmd_t"], stamps * 1e-9)
    np.testing.assert_array_equal(s["cmd_effort"], tau)
    verdict = torque_stability(s["cmd_effort"], np.full(2, 100.0), 0.0, dt=2e-3)
    assert verdict["stable"] and np.isfinite(verdict["torque_ripple_rms_nm"])


def test_stamped_commands_are_kept_over_the_torques():
    stamps = np.arange(1, 11) * 1_000_000
    tau = np.ones((10, 2))
    sent = [(s, NAMES, [5.0, 6.0]) for s in stamps]
    s = series_from_records([], sent, [], torques(stamps, tau), [], {})
    np.testing.assert_array_equal(s["cmd_effort"], np.tile([5.0, 6.0], (10, 1)))
    np.testing.assert_array_equal(s["tau"], tau)
