"""The circle scenarios (iiwa_circle, panda_circle, panda_circle_drives): physics, not
recorded numbers.

What the physics says (docs/scenarios.md, "iiwa_circle"):

- The task loop of ``conventional`` and ``consistent`` is the same, exactly decoupled
  target impedance: ``consistent``'s joint impedance acts through Γ_c, and J M⁻¹ Γ_c = 0.
  With an exact model the error left is the sampled loop's (the torque held over a step),
  first order in the step: halving the step halves it.
- ``conventional`` (eq. (3)-(5)) compensates only the task part of h, τ_comp = Jᵀ Λ J M⁻¹ h:
  the self-motion is left to gravity, and at these postures that is an unstable
  equilibrium (one real eigenvalue of the linearised closed loop above 0): the null space
  drifts. ``consistent`` holds it with the joint impedance.
- The paper's static projection (``ric``, eq. (16)) lets the joint impedance into the task
  (M_e J M⁻¹ τ_joint): it holds the weighted joint tighter than Γ_c and tracks worse. On
  the iiwa, whose wrist is light, it is stable at the scenario's friction (0.1 Nms/rad) and
  turns unstable (a complex pair above 0) when the controller models and the arm applies
  1.0: the law compensates the friction's task part only, what is left (Γ_c B dq) a task
  velocity drives into the null space, and J M⁻¹ Γ ≠ 0 closes the loop back into the
  task. ``consistent``'s task loop is the target impedance at any friction. On the Panda
  ``ric`` is stable.
- panda_circle / panda_circle_drives: gravity added by the controller's model or by the
  simulated drives (the same g(q): pybullet's and Pinocchio's agree to 1e-14 Nm) gives the
  same task loop; only the null-space part of g differs (``consistent`` leaves it to the
  joint impedance when the controller compensates), which J M⁻¹ Γ_c keeps out of the task.
"""

import numpy as np
import pinocchio as pin
import pytest

from ric_bringup.analysis.run_metrics import run
from ric_bringup.config import node_params
from ric_bringup.running.scenarios import load_run_config
from ric_controller.core import gains_from, make_task
from ric_controller.law import ControlState, Target, compute_torque
from ric_controller.node import controller_params, model_from_params, shared_params

# Simulated seconds of the iiwa runs, from conventional's falling null space: its
# unstable eigenvalue is +4.78 /s at the scenario's friction (0.1 Nms/rad), so the fall
# grows e-fold every 0.21 s; 0.75 s is 3.6 e-folds (the 2 s window at friction 1.0, +1.86
# /s, was 3.7): joint 3 at about 6.5 deg, far from its 170 deg limit (it falls past 140 deg
# by 1.5 s), so every law still acts on an arm clear of its limits. (Not much shorter: the
# stability verdict's torque ripple, the first command's step from zero averaged over the
# window, is 0.46 Nm at 0.75 s against its 0.5.)
WINDOW_S = 0.75


def _controller_params(scenario: str, m: int = 7) -> dict:
    p = {s.name: s.default for s in (*shared_params(), *controller_params(m))}
    p.update(node_params(load_run_config(scenario=scenario), "ric_controller"))
    return p


def closed_loop_matrix(
    scenario: str, mode: str, friction: float | None = None, arm_friction: float | None = None
) -> np.ndarray:
    """A (2m, 2m) [1/s, 1/s²] of the closed loop d/dt (q, dq) = A (q, dq) linearised at the
    scenario's initial posture at rest, X_d and θ_d held there, the controller's model
    taken as the arm (central differences of M⁻¹(τ − h)). ``friction``: the viscous
    friction [Nms/rad] the controller models (None: the scenario's); ``arm_friction``: the
    one the arm applies (None: the same)."""
    p = _controller_params(scenario)
    if friction is not None:
        p["friction"] = friction
    model = model_from_params(p)
    task = make_task(model, p)
    gains = gains_from({**p, "mode": mode})
    m = model.m
    # what the arm's h has that the model's has not: (b_arm − b_model) dq
    extra = (model.friction if arm_friction is None else arm_friction) - model.friction
    q0 = np.deg2rad(p["initial_joint_angles_deg"])
    t0 = model.evaluate(q0, np.zeros(m))
    x0 = np.concatenate((t0.p, pin.log3(t0.R)))
    target = Target(x0, np.zeros(6), np.zeros(6), q0, np.zeros(m), np.zeros(m))

    def ddq(q, dq):
        tau = compute_torque(ControlState(q, dq, np.zeros(6)), target, gains, model, task).tau
        terms = model.evaluate(q, dq)
        return np.linalg.solve(terms.M, tau - terms.h - extra * dq)

    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    eps = 1e-6
    for i in range(2 * m):
        d = np.zeros(2 * m)
        d[i] = eps
        A[m:, i] = (ddq(q0 + d[:m], d[m:]) - ddq(q0 - d[:m], -d[m:])) / (2 * eps)
    return A


def closed_loop_eigenvalues(scenario: str, mode: str, **friction) -> np.ndarray:
    """Eigenvalues (2m,) [1/s] of :func:`closed_loop_matrix`."""
    return np.linalg.eigvals(closed_loop_matrix(scenario, mode, **friction))


@pytest.mark.parametrize("scenario", ["iiwa_circle", "panda_circle"])
def test_conventional_leaves_the_null_space_to_gravity_consistent_holds_it(scenario):
    conv = closed_loop_eigenvalues(scenario, "conventional")
    unstable = conv[conv.real > 1e-3]
    assert len(unstable) == 1  # the self-motion (one degree of freedom) falling
    assert abs(unstable[0].imag) < 1e-9  # a fall, not an oscillation
    # and fast enough to show in the run: it grows e-fold within the circle's 4 s (a
    # null space left neutral, h compensated whole, would give 0: no drift but from the
    # motion)
    assert unstable[0].real > 1.0 / 4.0
    assert closed_loop_eigenvalues(scenario, "consistent").real.max() < 0


def _matched(found: np.ndarray, wanted: np.ndarray, tol: float) -> int:
    """How many eigenvalues of ``wanted`` have one of ``found`` within ``tol`` [1/s] (each of
    ``found`` used once)."""
    left, n = list(found), 0
    for w in wanted:
        k = int(np.argmin(np.abs(np.array(left) - w)))
        if abs(left[k] - w) < tol:
            left.pop(k)
            n += 1
    return n


def test_ric_on_the_iiwa_is_stable_at_its_friction_and_the_modelled_friction_destabilises_it():
    # at the scenario's friction (0.1 Nms/rad) the paper's static projection is stable on
    # the iiwa, as on the Panda
    assert closed_loop_eigenvalues("iiwa_circle", "ric").real.max() < 0
    assert closed_loop_eigenvalues("panda_circle", "ric").real.max() < 0
    # 1.0, modelled by the controller and applied by the arm: an oscillation that grows
    both = closed_loop_eigenvalues("iiwa_circle", "ric", friction=1.0)
    worst = both[both.real.argmax()]
    assert worst.real > 0 and abs(worst.imag) > 0
    # not the friction itself: the arm applying 1.0 that the controller does not model
    # (nothing of it compensated) leaves the loop stable
    assert (
        closed_loop_eigenvalues("iiwa_circle", "ric", friction=0.0, arm_friction=1.0).real.max() < 0
    )


def test_the_friction_tau_comp_leaves_destabilises_ric_through_the_null_space():
    # With the model exact, the friction in the closed loop is B dq less τ_comp's
    # Jᵀ Λ J M⁻¹ B dq: Γ_c B dq, which through M⁻¹ gives no task acceleration
    # (J M⁻¹ Γ_c = 0) but which a task velocity drives into the null space (B is not
    # proportional to M). Take out of ric's loop at 1.0 Nms/rad only that path (task
    # velocity -> null-space acceleration through the friction, in the coordinates
    # dq = M⁻¹JᵀΛ Ẋ + n ṡ) and it is stable: what destabilises it is this path closed back
    # into the task by the static projection's J M⁻¹ Γ ≠ 0.
    p = _controller_params("iiwa_circle")
    model = model_from_params(p)
    terms = model.evaluate(np.deg2rad(p["initial_joint_angles_deg"]), np.zeros(model.m))
    J = np.vstack((terms.J, terms.J_w))
    T = np.column_stack(
        (terms.Minv @ J.T @ np.linalg.inv(J @ terms.Minv @ J.T), np.linalg.svd(J)[2][-1])
    )  # (m, m): (Ẋ, ṡ) -> dq
    m, l = model.m, J.shape[0]
    A = closed_loop_matrix("iiwa_circle", "ric", friction=1.0)
    assert np.linalg.eigvals(A).real.max() > 0
    friction_part = np.linalg.solve(
        T, (A - closed_loop_matrix("iiwa_circle", "ric", friction=0.0))[m:, m:] @ T
    )  # in (Ẋ, ṡ) coordinates
    path = np.zeros((m, m))
    path[l:, :l] = friction_part[l:, :l]  # the null-space row, the task-velocity columns
    A[m:, m:] -= T @ path @ np.linalg.inv(T)
    assert np.linalg.eigvals(A).real.max() < 0
    # consistent: the friction reaches its null space only (J M⁻¹ Γ_c = 0). 2l of its 2m
    # eigenvalues, the task loop's, are the same at 0.1 and at 1.0 (to 0.01 /s: the finite
    # differences split the rotation's double root at −50 by about that), only the null
    # space's pair moves; ric's move
    l2 = 2 * l
    cons = [closed_loop_eigenvalues("iiwa_circle", "consistent", friction=b) for b in (0.1, 1.0)]
    assert _matched(*cons, 0.01) == l2
    ric = [closed_loop_eigenvalues("iiwa_circle", "ric", friction=b) for b in (0.1, 1.0)]
    assert _matched(*ric, 0.01) < l2


def null_space_sag_deg(scenario: str, joint: int) -> float:
    """|q − θ_d| [deg] of ``joint`` at rest at the initial posture under ``consistent``
    with the controller compensating gravity: τ_comp = Jᵀ Λ J M⁻¹ h leaves the null-space
    part of g to the joint impedance. With the task held (J dθ = 0: dθ = n s, n the unit
    null-space direction) and nᵀ Jᵀ = 0, nᵀ Γ_c = nᵀ, the self-motion's balance is
    nᵀ K_j* n s + nᵀ g = 0."""
    p = _controller_params(scenario)
    model = model_from_params(p)
    q0 = np.deg2rad(p["initial_joint_angles_deg"])
    terms = model.evaluate(q0, np.zeros(model.m))  # at rest: h = g(q0)
    n = np.linalg.svd(np.vstack((terms.J, terms.J_w)))[2][-1]
    s = -(n @ terms.h) / (n @ (np.asarray(p["K_j_des"]) * n))
    return float(np.degrees(abs(n[joint] * s)))


def _run(tmp_path, name, mode, tag="", **kw):
    # in one process: the physics is the subject, and the in-process run is the ROS run bit
    # for bit (test_inproc_arms.py, iiwa_circle)
    out = tmp_path / f"{name}-{mode}{tag}"
    m = run(scenario=name, mode=mode, out=out, transport="inproc", **kw)
    assert m["healthy"], m["health_problems"]
    assert m["stable"]
    return m


def test_iiwa_consistent_tracks_like_conventional_and_holds_the_elbow(tmp_path):
    conv = _run(tmp_path, "iiwa_circle", "conventional", duration=WINDOW_S)
    cons = _run(tmp_path, "iiwa_circle", "consistent", duration=WINDOW_S)
    cons_2k = _run(
        tmp_path,
        "iiwa_circle",
        "consistent",
        "-2k",
        duration=WINDOW_S,
        params={"ric_sim": {"rate_hz": 2000.0}},
    )
    joint = "lbr_iiwa_joint_3"
    assert list(cons["posture_error_max_deg"]) == [joint]
    # the premise: conventional's arm is still clear of joint 3's limit (170 deg)
    assert conv["joint_excursion_deg"][joint] < 90.0
    # the exactly decoupled loop's error is the sampled loop's: first order in the step
    for key in ("position_error_max_mm", "position_error_rms_mm"):
        assert cons_2k[key] == pytest.approx(cons[key] / 2, rel=0.1), key
        # the same task loop in both laws: the same error, but for the configuration
        # (conventional's null space has moved, joint 3 by ~6 deg)
        assert conv[key] == pytest.approx(cons[key], rel=0.1), key
    # consistent holds the weighted joint; conventional's null space falls away
    assert cons["posture_error_max_deg"][joint] < 0.1 * conv["posture_error_max_deg"][joint]


def test_iiwa_ric_is_stable_at_its_friction_holds_the_elbow_tighter_and_leaks(tmp_path):
    ric = _run(tmp_path, "iiwa_circle", "ric", duration=WINDOW_S)  # stable: _run asserts it
    cons = _run(tmp_path, "iiwa_circle", "consistent", duration=WINDOW_S)
    joint = "lbr_iiwa_joint_3"
    # eq. (16) keeps the weighted joint's impedance (W), Γ_c does not weight
    assert ric["posture_error_max_deg"][joint] < 0.5 * cons["posture_error_max_deg"][joint]
    # and its leak M_e J M⁻¹ τ_joint is a task error the decoupled loop does not have
    assert ric["position_error_max_mm"] > 2 * cons["position_error_max_mm"]
    assert ric["orientation_error_max_deg"] > 2 * cons["orientation_error_max_deg"]


def test_the_panda_tracks_alike_whoever_compensates_gravity(tmp_path):
    # the whole run: the turn and 1 s at rest at the start posture, where it ends
    own = _run(tmp_path, "panda_circle", "consistent")
    drives = _run(tmp_path, "panda_circle_drives", "consistent")
    assert own["position_error_max_mm"] > 0  # a sampled loop: never exactly on X_d
    # the same task loop: the torques differ only by the null-space part of g, which
    # J M⁻¹ Γ_c keeps out of the task (and the posture it leaves, below)
    for key in ("position_error_max_mm", "position_error_rms_mm"):
        assert drives[key] == pytest.approx(own[key], rel=0.05), key
    # at rest the weighted joint sags by what the null-space gravity asks of the joint
    # impedance when the controller compensates, and not at all when the drives do
    joint = "panda_joint3"
    sag = null_space_sag_deg("panda_circle", 2)
    assert sag > 1e-3
    assert own["posture_error_final_deg"][joint] == pytest.approx(sag, rel=0.05)
    assert drives["posture_error_final_deg"][joint] < 0.1 * sag
