"""Redundant Impedance Control (RIC): the control law as pure numpy functions.

Modules:
    model       -- rigid-body model of an arm from a URDF (Pinocchio): M, h, J, J̇q̇,
                   reduced to the controlled joints.
    task        -- task coordinates: polar crank coordinates (φ, r) or Cartesian.
    pose_task   -- the 6-D pose task (position and orientation error log(R R_dᵀ)).
    trajectory  -- the paper's equilibrium trajectory, eq. (19); a circle, a held pose,
                   quintic moves to a target pose.
    projection  -- joint-impedance projectors: eq. (16) and the dynamically consistent one.
    law         -- the torque of one control step, eq. (3)-(7).
    core        -- the controller's per-step work, composing: pairing (the wrench each
                   state takes, the tare), targets (the trajectory and the live targets),
                   blend (gains, θ_d and mode after a change), limiter (torque and rate
                   limits), guard; core_params (the parameters' checks together).

Nothing here imports rclpy; the ROS 2 node lives in ``ric_controller.node``.
"""
