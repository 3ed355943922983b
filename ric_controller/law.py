"""The torque of one control step: conventional impedance control and RIC.

Conventional impedance control, eq. (3)-(5) (no inverse Jacobian):

    τ = τ_effector + τ_comp
    τ_effector = Jᵀ [Λ {M_e⁻¹(−K_e dX − B_e dẊ) + Ẍ_d − J̇θ̇} + (I − Λ M_e⁻¹) F_ext]   (4)
    τ_comp     = Jᵀ Λ J M⁻¹ h                                                       (5)

with Λ = (J M⁻¹ Jᵀ)⁻¹ the task-space inertia (the paper's W(θ)⁻¹, called
``task_mobility``⁻¹ here so that W stays the weighting matrix).

RIC, eq. (6)-(7), adds the joint impedance

    τ_joint = −M_j dθ̈ − B_j dθ̇ − K_j dθ,   M_j = Γ M_j*, B_j = Γ B_j*, K_j = Γ K_j*,

with Γ from eq. (16) (mode ``ric``) or the dynamically consistent projector (mode
``consistent``).

The joint-acceleration term: dθ̈ = θ̈ − θ̈_d needs the acceleration that τ_joint itself
produces. The law resolves it through the model: with τ₀ = τ_effector + τ_comp − B_j dθ̇
− K_j dθ, the arm's equation M θ̈ + h = τ₀ − M_j(θ̈ − θ̈_d) − Jᵀ F_ext gives

    (M + M_j) θ̈ = τ₀ + M_j θ̈_d − h − Jᵀ F_ext,   then τ = τ₀ − M_j (θ̈ − θ̈_d).

With exact model terms the closed loop is then (docs/paper.md)

    M_e dẌ + B_e dẊ + K_e dX = −F_ext + M_e J M⁻¹ τ_joint,

the target impedance (2) for ``conventional`` and ``consistent`` (J M⁻¹ τ_joint = 0), and
for ``ric`` a deviation M_e J M⁻¹ τ_joint (the paper's projection is only static).

Sign convention: F_ext is the force the end-effector exerts on the environment (eq. (1)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._linalg import dot, solve
from .model import ModelTerms, RobotModel
from .projection import _consistent_projector, _paper_projector
from .task import TaskTerms

MODES = ("conventional", "ric", "consistent")

ERR_MODE = "mode must be one of {modes}, got {value!r}"
ERR_SHAPE = "{name} must be a finite {shape} matrix, got shape {got}"
ERR_FINITE = "{name} must be finite"
ERR_POSITIVE = "{name} must be positive definite (symmetric, every diagonal entry > 0)"
ERR_NONNEG = "{name} must have non-negative diagonal entries"
ERR_DAMPING = "singularity damping must be finite and >= 0, got {value!r}"


@dataclass(frozen=True)
class Gains:
    """Impedance gains of the law (l task coordinates, m joints).

    Attributes:
        M_e, B_e, K_e: (l, l) target end-effector inertia, damping, stiffness (task units).
        M_j_des, B_j_des, K_j_des: (m, m) desired joint impedance M_j*, B_j*, K_j*.
        weight: (m,) diagonal of the weighting matrix W of eq. (13), all > 0.
        mode: ``conventional`` (eq. 3-5), ``ric`` (eq. 6-7 with Γ of eq. 16) or
            ``consistent`` (eq. 6-7 with the dynamically consistent projector).
        damping: λ² ≥ 0 of the damped least squares used in every l×l inversion.
    """

    M_e: np.ndarray
    B_e: np.ndarray
    K_e: np.ndarray
    M_j_des: np.ndarray
    B_j_des: np.ndarray
    K_j_des: np.ndarray
    weight: np.ndarray
    mode: str = "ric"
    damping: float = 0.0
    # derived by _derive, once per set of gains (not arguments, not compared)
    _inv_w2: np.ndarray = field(init=False, repr=False, compare=False)
    _M_e_inv: np.ndarray = field(init=False, repr=False, compare=False)
    _damping_eye: np.ndarray = field(init=False, repr=False, compare=False)
    _G_eff: np.ndarray = field(init=False, repr=False, compare=False)
    _G_joint: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("M_e", "B_e", "K_e", "M_j_des", "B_j_des", "K_j_des", "weight"):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=float))
        errors = validate_gains(self)
        if errors:
            raise ValueError("; ".join(errors))
        _derive(self)  # derived once here, not in the per-step path

    @classmethod
    def from_diagonals(
        cls, M_e, B_e, K_e, M_j_des, B_j_des, K_j_des, weight, mode="ric", damping=0.0
    ) -> Gains:
        """Gains from the diagonals of every matrix (the form of the paper's values)."""
        d = np.diag
        return cls(
            d(M_e),
            d(B_e),
            d(K_e),
            d(M_j_des),
            d(B_j_des),
            d(K_j_des),
            np.asarray(weight, dtype=float),
            mode,
            damping,
        )

    @classmethod
    def trusted(cls, **fields) -> Gains:
        """Gains from fields known to be valid (a convex combination of validated gains, or
        validated gains with another mode), without re-validating: the per-step path of a
        blend uses it."""
        g = cls.__new__(cls)
        for name, value in fields.items():
            object.__setattr__(g, name, value)
        _derive(g)
        return g

    @property
    def l(self) -> int:
        return self.M_e.shape[0]

    @property
    def m(self) -> int:
        return self.weight.shape[0]


def validate_gains(g: Gains) -> list[str]:
    """Every reason why ``g`` is not a usable set of gains (empty when it is)."""
    errors: list[str] = []
    if g.mode not in MODES:
        errors.append(ERR_MODE.format(modes=MODES, value=g.mode))
    l = g.M_e.shape[0] if g.M_e.ndim == 2 else -1
    m = g.weight.shape[0] if g.weight.ndim == 1 else -1
    for name, n in (
        ("M_e", l),
        ("B_e", l),
        ("K_e", l),
        ("M_j_des", m),
        ("B_j_des", m),
        ("K_j_des", m),
    ):
        a = getattr(g, name)
        if n < 1 or a.shape != (n, n):
            errors.append(ERR_SHAPE.format(name=name, shape=f"({n}, {n})", got=a.shape))
        elif not np.all(np.isfinite(a)):
            errors.append(ERR_FINITE.format(name=name))
        elif name == "M_e" and (
            np.any(np.diag(a) <= 0) or not np.allclose(a, a.T) or np.linalg.eigvalsh(a).min() <= 0
        ):
            errors.append(ERR_POSITIVE.format(name=name))
        elif name != "M_e" and np.any(np.diag(a) < 0):
            errors.append(ERR_NONNEG.format(name=name))
    if m < 1 or not np.all(np.isfinite(g.weight)):
        errors.append(ERR_FINITE.format(name="weight"))
    elif np.any(g.weight <= 0):
        errors.append(ERR_POSITIVE.format(name="weight"))
    if not (np.isfinite(g.damping) and g.damping >= 0):
        errors.append(ERR_DAMPING.format(value=g.damping))
    return errors


def _derive(g: Gains) -> None:
    """Matrices the per-step path uses, computed once per set of gains:
    ``_G_eff`` = −M_e⁻¹ [K_e, B_e, I] (l, 3l), so that M_e⁻¹(−K_e dX − B_e dẊ − F) is one
    product with [dX; dẊ; F]; ``_G_joint`` = [B_j*, K_j*, −M_j*] (m, 3m), so that
    z = B_j* dθ̇ + K_j* dθ − M_j* θ̈_d is one product with [dθ̇; dθ; θ̈_d]."""
    M_e_inv = np.linalg.inv(g.M_e)
    object.__setattr__(g, "_inv_w2", 1.0 / (g.weight * g.weight))
    object.__setattr__(g, "_M_e_inv", M_e_inv)
    object.__setattr__(g, "_damping_eye", g.damping * np.eye(g.l))
    object.__setattr__(g, "_G_eff", -np.hstack((M_e_inv @ g.K_e, M_e_inv @ g.B_e, M_e_inv)))
    object.__setattr__(g, "_G_joint", np.hstack((g.B_j_des, g.K_j_des, -g.M_j_des)))


@dataclass(slots=True)
class ControlState:
    """Measured state of the arm.

    Attributes:
        q, dq: (m,) joint positions [rad] and velocities [rad/s].
        f_ext: (3,) force the end-effector exerts on the environment, world frame [N]
            (the paper's F_ext; in the experiment, the low-passed sensor force); for the
            pose task also (6,), a wrench (F, τ) [N, Nm], τ about the end-effector point.
        f_desired: (3,) or (6,) the desired contact force (wrench) F_d, world frame, or
            None: the target impedance then answers F_ext − F_d (:func:`compute_torque`).
    """

    q: np.ndarray
    dq: np.ndarray
    f_ext: np.ndarray
    f_desired: np.ndarray | None = None


@dataclass(slots=True)
class Target:
    """Desired motion: task equilibrium trajectory and desired joint trajectory.

    Attributes:
        x_d, dx_d, ddx_d: (l,) X_d, Ẋ_d, Ẍ_d (task units).
        q_d, dq_d, ddq_d: (m,) θ_d, θ̇_d, θ̈_d [rad, rad/s, rad/s²].
    """

    x_d: np.ndarray
    dx_d: np.ndarray
    ddx_d: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray


@dataclass(slots=True)
class TorqueParts:
    """Result of one control step (m joints, l task coordinates).

    Attributes:
        tau: (m,) commanded torque τ = τ_effector + τ_comp + τ_joint [Nm].
        tau_effector, tau_comp, tau_joint: (m,) its parts, eq. (4), (5), (7).
        ddq: (m,) joint acceleration the model predicts under τ [rad/s²].
        x, xdot: (l,) task coordinates X and Ẋ (φ continuous from the previous measurement
            when one was given, else on the branch nearest X_d).
        dx: (l,) deviation dX = X − X_d.
        f_task: (l,) F_ext in task coordinates.
        Gamma: (m, m) projector used, or None in ``conventional`` mode.
    """

    tau: np.ndarray
    tau_effector: np.ndarray
    tau_comp: np.ndarray
    tau_joint: np.ndarray
    ddq: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    dx: np.ndarray
    f_task: np.ndarray
    Gamma: np.ndarray | None


def torque_law(
    terms: ModelTerms,
    task_terms: TaskTerms,
    f_task: np.ndarray,
    state: ControlState,
    target: Target,
    gains: Gains,
) -> TorqueParts:
    """RIC / conventional torque from already evaluated model and task terms.

    Args:
        terms: model terms at ``state`` (M, M⁻¹, h; world point quantities unused here).
        task_terms: task terms at ``state`` (X, Ẋ, J (l, m), J̇θ̇).
        f_task: (l,) F_ext in task coordinates.
        state, target, gains: as in :func:`compute_torque`.
    """
    J, Minv, h = task_terms.J, terms.Minv, terms.h
    Jt = J.T
    dx = task_terms.x - target.x_d
    ddx = task_terms.xdot - target.dx_d
    MinvJt = dot(Minv, Jt)  # (m, l)
    task_mobility = dot(J, MinvJt)  # J M⁻¹ Jᵀ (l, l)
    S = task_mobility + gains._damping_eye if gains.damping else task_mobility
    u_eff = dot(gains._G_eff, np.concatenate((dx, ddx, f_task))) + (target.ddx_d - task_terms.dJ_dq)
    # Λ = S⁻¹ applied to the right-hand sides of (4) and (5) in one solve; J M⁻¹ h is
    # hᵀ (M⁻¹ Jᵀ), M⁻¹ being symmetric.
    lam_u = solve(S, np.array((u_eff, dot(h, MinvJt))).T)  # (l, 2)
    tau_task = dot(Jt, lam_u)  # (m, 2): Jᵀ Λ u_eff, Jᵀ Λ J M⁻¹ h
    JtF = dot(Jt, f_task)
    tau_comp = tau_task[:, 1]  # eq. (5)
    tau_effector = tau_task[:, 0] + JtF  # eq. (4)
    tau_0 = tau_effector + tau_comp
    # τ₀ − h − Jᵀ F, the torque left for acceleration (Jᵀ F cancels out of τ₀)
    tau_free = tau_task[:, 0] + tau_comp - h

    if gains.mode == "conventional":
        ddq = dot(Minv, tau_free)
        return TorqueParts(
            tau_0,
            tau_effector,
            tau_comp,
            np.zeros_like(tau_0),
            ddq,
            task_terms.x,
            task_terms.xdot,
            dx,
            f_task,
            None,
        )

    if gains.mode == "ric":
        Gamma = _paper_projector(
            J, gains._inv_w2, gains._damping_eye if gains.damping else None
        )  # eq. (16)
    else:
        Gamma = _consistent_projector(J, MinvJt, S)
    # τ_joint = −Γ [M_j*(θ̈ − θ̈_d) + B_j* dθ̇ + K_j* dθ]  (eq. (7) with (15), (17), (18))
    #         = −Γ (M_j* θ̈ + z),   z = B_j* dθ̇ + K_j* dθ − M_j* θ̈_d.
    z = dot(
        gains._G_joint, np.concatenate((state.dq - target.dq_d, state.q - target.q_d, target.ddq_d))
    )
    # Resolve θ̈ through the model (module docstring): (M + Γ M_j*) θ̈ = τ₀ − Γ z − h − Jᵀ F.
    ddq = solve(terms.M + dot(Gamma, gains.M_j_des), tau_free - dot(Gamma, z))
    tau_joint = -dot(Gamma, dot(gains.M_j_des, ddq) + z)
    return TorqueParts(
        tau_0 + tau_joint,
        tau_effector,
        tau_comp,
        tau_joint,
        ddq,
        task_terms.x,
        task_terms.xdot,
        dx,
        f_task,
        Gamma,
    )


def compute_torque(
    state: ControlState,
    target: Target,
    gains: Gains,
    model: RobotModel,
    task,
    x_previous: np.ndarray | None = None,
    terms: ModelTerms | None = None,
) -> TorqueParts:
    """The whole torque of one control step, eq. (3)-(7).

    Args:
        state: measured q, dq (m,) and F_ext (3,) world frame.
        target: X_d, Ẋ_d, Ẍ_d (l,) and θ_d, θ̇_d, θ̈_d (m,).
        gains: impedance gains and mode.
        model: the arm's :class:`RobotModel`.
        task: a task (``PolarTask``, ``CartesianTask``, ``PoseTask``) of dimension l.
        x_previous: (l,) the previous step's measured X. Its φ selects the branch of φ:
            a crank turns continuously, so φ is the angle within π of the last one, and
            dX = X − X_d can exceed π when the crank falls that far behind. None: the
            branch nearest X_d (a single state with no history).
        terms: ``model.evaluate(state.q, state.dq)`` when the caller has it already (the
            controller core's step, whose force filter needs the same posture); None:
            evaluated here.

    A desired contact force F_d (``state.f_desired``): the impedance answers the force
    error, M_e dẌ + B_e dẊ + K_e dX = −(F_ext − F_d). The law is evaluated with F_ext − F_d
    (its eq. (4) term (I − Λ M_e⁻¹) F) and Jᵀ F_d is added back, so that Jᵀ F_ext still
    cancels the measured contact force on the arm: τ = τ(F_ext − F_d) + Jᵀ F_d. The
    joint-acceleration resolution is unchanged by it (Jᵀ F cancels out there).

    Returns:
        :class:`TorqueParts` (``f_task``: F_ext − F_d in task coordinates). No hidden
        state: the same inputs give the same torque.
    """
    if terms is None:
        terms = model.evaluate(state.q, state.dq)
    f_d = state.f_desired
    f = state.f_ext if f_d is None else _less(state.f_ext, f_d)
    task_terms = task.terms(terms, state.dq, target.x_d, x_previous, f)
    parts = torque_law(terms, task_terms, task_terms.f, state, target, gains)
    if f_d is not None:
        jt_fd = dot(task_terms.J.T, task.force_to_task(terms.p, f_d))
        parts.tau = parts.tau + jt_fd
        parts.tau_effector = parts.tau_effector + jt_fd
    return parts


def _less(f: np.ndarray, f_d: np.ndarray) -> np.ndarray:
    """f − f_d of a force (3,) and a force or wrench (3,)/(6,): the longer's length."""
    out = np.zeros(max(len(f), len(f_d)))
    out[: len(f)] = f
    out[: len(f_d)] -= f_d
    return out
