"""The F/T sensor's bias end to end, over ROS (both nodes as processes, lockstep): the
simulator adds a constant bias and seeded white noise to its wrench (ft.bias,
ft.noise_std), the controller is tared through ~/tare while the arm is still, before the
turn; that run turns the crank as a run without bias, to within what the noise leaves in
the tared offset. An untared biased run does not.

The controller keeps its force loop open until the tare (ft.wait_for_tare): the arm holds
the crank from t = 0, and a closed force loop turns an offset along the crank's bearing
into a real contact force at once: with the law's feedthrough (I - Lambda M_e^-1) f the
arm pushes (1 - M_e / Lambda) of it into the bearing (Lambda_rr 6.1 kg at the start
posture, M_e 0.1 kg), the sensor reads about M_e / Lambda (2 %) of it and a tare finds
that little (measured: 0.006 N of a 3 N bias).

The three runs have the same noise (one seed: the noise of a stamp is the same in each)
and pause at t = 1 ms (stop_at_s) while ~/tare is called, so that its window opens at the
next state (should the request come after the resume, a few ms later: the arm is still
as still, and the bounds are from the offset found). tool.mass stays 0: the tool's
weight is not part of this.
"""

import math
import re
import time

import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

import ric_msgs_py as contract
from ric_bringup.config import load_config, node_params
from ric_bringup.paths import DEFAULT_CONFIG
from ric_bringup.record.monitor import STEP_TOPICS, series_from_messages
from ric_bringup.record.recording import deserialize, read_recording
from ric_bringup.running.orchestrator import System, prepare_config
from ric_controller.model import RobotModel
from ric_msgs_py.robot import package_urdf

START_S = 1.0  # trajectory.start_s: the arm is still before it
DURATION = START_S + 3.0  # the 2 s turn and 1 s to settle
PAUSE_S = 0.001  # where the simulator waits while ~/tare is called
BIAS = (3.0, -2.0, 1.5, 0.0, 0.0, 0.0)  # [N], [Nm], world frame
NOISE = 0.2  # [N]
WAIT_S = 60.0


def _spin_until(monitor, pred, what):
    end = time.monotonic() + WAIT_S
    while not pred() and time.monotonic() < end:
        monitor.spin(0.01)
    assert pred(), f"no {what} within {WAIT_S:g} s"


def _call(monitor, srv, name, request):
    client = monitor.node.create_client(srv, name)
    assert client.wait_for_service(timeout_sec=WAIT_S), name
    return client.call_async(request)


def crank_run(out, bias, tare):
    """A lockstep run with the sensor's ``bias`` and the noise; with ``tare``, ~/tare is
    called at the pause (the force loop open until it succeeds). (the tare's response or
    None, the run's arrays)."""
    params = {
        "ric_controller": {"trajectory.start_s": START_S, "ft.wait_for_tare": tare},
        "ric_sim": {
            "ft.bias": list(bias),
            "ft.noise_std": NOISE,
            "ft.seed": 7,
            "stop_at_s": PAUSE_S,
        },
    }
    cfg = prepare_config(None, "ric", True, params)
    record = {"duration_s": DURATION, "mode": "ric", "sim_mode": "lockstep", "transport": "ros"}
    response = None
    with System(cfg, out, record=record, keep=False) as system:
        m = system.monitor
        _spin_until(m, lambda: m.update_sim_time() >= PAUSE_S - 1e-9, "pause")
        tared = (
            _call(m, Trigger, f"/{contract.CONTROLLER_NODE}/tare", Trigger.Request())
            if tare
            else None
        )
        resume = _call(
            m,
            SetParameters,
            f"/{contract.SIM_NODE}/set_parameters",
            SetParameters.Request(
                parameters=[Parameter("stop_at_s", value=DURATION).to_parameter_msg()]
            ),
        )
        _spin_until(m, resume.done, "answer to set_parameters")
        assert resume.result().results[0].successful
        if tared is not None:
            _spin_until(m, tared.done, "answer to ~/tare")
            response = tared.result()
        _spin_until(m, lambda: m.update_sim_time() >= DURATION - 1e-9, "end of the run")
        assert m.drain(round(DURATION * 1e9), timeout=30.0)
        system.check()
    topics, _ = read_recording(out)
    return response, series_from_messages({t: deserialize(topics, t) for t in STEP_TOPICS})


def reference_run(out, bias):
    """The run of ``bias`` and the noise without a tare, in one process: the lockstep ROS
    run bit for bit (test_inproc.py), whose pause changes no state (nothing is called in
    it), so only the tared run pays for the nodes' processes and DDS. (None, its arrays)."""
    from ric_bringup.analysis.run_metrics import run

    params = {
        "ric_controller": {"trajectory.start_s": START_S, "ft.wait_for_tare": False},
        "ric_sim": {"ft.bias": list(bias), "ft.noise_std": NOISE, "ft.seed": 7},
    }
    run(mode="ric", duration=DURATION, out=out, params=params, transport="inproc")
    topics, _ = read_recording(out)
    return None, series_from_messages({t: deserialize(topics, t) for t in STEP_TOPICS})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("ft_tare_e2e")
    out = {
        "unbiased": reference_run(base / "unbiased", (0.0,) * 6),
        "tared": crank_run(base / "tared", BIAS, tare=True),
        "untared": reference_run(base / "untared", BIAS),
    }
    t = out["unbiased"][1]["state_t"]
    for _, s in out.values():  # the same stamps, so the runs compare row by row
        assert np.array_equal(s["state_t"], t)
    return out


def offset_error(response):
    """The tared offset less the bias (3,) [N], from the tare's answer (4 decimals), and
    the number of readings averaged."""
    assert response.success, response.message
    found = re.search(r"offset \[([^\]]+)\] N .* mean of (\d+) readings", response.message)
    offset = np.array([float(v) for v in found.group(1).split(",")])
    return offset - BIAS[:3], int(found.group(2))


def bounds(force_error, postures):
    """What a constant error ``force_error`` (3,) [N] (world frame) of the force the law
    takes moves the run through ``postures`` (joint angles, rows) by, at most: (crank
    angle [rad], joints (4,) [rad]).

    Along the crank the arm obeys the target impedance, M_e ë + B_e ė + K_e e = r f_t
    (phi row; the bearing holds the radius), with f_t the error's tangential part, at most
    its in-plane size. Critically damped with the paper's gains (B_e = 2 sqrt(M_e K_e)):
    its response to an input never exceeds the input's static deflection, r |f| / K_e.
    The hand moves r times that along the circle, and the arm follows it as the weighted
    pseudo-inverse J_W+ = W^-1 J^T (J W^-1 J^T)^-1 of eq. (13) resolves it (its
    self-motion held by the joint impedance): joint i by at most the norm of row i,
    largest over the run's postures."""
    ctl = node_params(load_config(DEFAULT_CONFIG), contract.CONTROLLER_NODE)
    r, K_phi = ctl["crank.radius"], ctl["K_e"][0]
    M_phi, B_phi = ctl["M_e"][0], ctl["B_e"][0]
    assert B_phi >= 2 * math.sqrt(M_phi * K_phi) - 1e-9  # no overshoot: the bound holds
    dphi = r * np.hypot(*force_error[:2]) / K_phi
    model = RobotModel(package_urdf(), "ee")
    W_inv = np.diag(1.0 / np.array(ctl["weight"]))
    rows = []
    for q in postures:
        J = model.evaluate(q, np.zeros(4)).J[:2]
        rows.append(np.linalg.norm(W_inv @ J.T @ np.linalg.inv(J @ W_inv @ J.T), axis=1))
    return dphi, np.max(rows, axis=0) * r * dphi


def postures(runs):
    return runs["unbiased"][1]["q"][::20]


def deviation(runs, name):
    """(crank angle, joints (4,)) [rad]: the largest difference of run ``name`` from the
    unbiased run, from the turn's start on."""
    a, b = runs["unbiased"][1], runs[name][1]
    turn = a["state_t"] >= START_S  # (the crank's deviation is its tracking's: one target)
    crank = np.abs(np.unwrap(b["crank"]) - np.unwrap(a["crank"]))[turn].max()
    return crank, np.abs(b["q"] - a["q"])[turn].max(axis=0)


def test_the_tare_finds_the_bias_to_within_the_mean_of_its_noise(runs):
    error, n = offset_error(runs["tared"][0])
    assert n == 101  # ft.tare_window_s 0.1 s at 1 kHz, both ends
    # each component: the mean of n readings' noise, std NOISE / sqrt(n)
    np.testing.assert_allclose(error, 0.0, rtol=0, atol=5 * NOISE / math.sqrt(n))


def test_a_tared_biased_run_turns_the_crank_as_the_unbiased_run_within_the_noise(runs):
    error, _ = offset_error(runs["tared"][0])
    crank_bound, joint_bound = bounds(error, postures(runs))
    crank, joints = deviation(runs, "tared")
    assert crank <= crank_bound, (math.degrees(crank), math.degrees(crank_bound))
    assert np.all(joints <= joint_bound), (np.degrees(joints), np.degrees(joint_bound))


def test_an_untared_biased_run_does_not(runs):
    error, _ = offset_error(runs["tared"][0])
    crank_bound, joint_bound = bounds(error, postures(runs))
    crank, joints = deviation(runs, "untared")
    assert crank > 10 * crank_bound, (math.degrees(crank), math.degrees(crank_bound))
    assert np.all(joints[1:3] > 10 * joint_bound[1:3]), np.degrees(joints)
    # ... and the bounds are of the right size: the whole bias moves the run within them
    crank_b, joint_b = bounds(np.array(BIAS[:3]), postures(runs))
    assert crank <= crank_b and np.all(joints <= joint_b), (
        np.degrees(crank),
        np.degrees(crank_b),
        np.degrees(joints),
        np.degrees(joint_b),
    )
