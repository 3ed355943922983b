"""The suite's three tiers, and a guard that keeps each file in the tier it is listed in.

- ``unit``: pure functions and in-process objects (the law, the model, the world, the
  cores, the metrics of a series), each test a matter of seconds: no ROS context, no
  process. ``make test-fast`` runs this tier alone.
- ``node``: one node or its harness in a private rclpy Context of this process: no process.
- ``system``: whole runs, as real processes (``ric run``, the nodes, the CLI, DDS between
  them) or in one process (``--transport inproc``), and the animations drawn from them.

A file not listed is ``system`` (run by ``make test``, never by ``make test-fast``). The
guard makes the table true: a ``unit`` test that creates an rclpy Context or starts a
process, or a ``node`` test that starts a process, fails naming the tier to move it to.
"""

from __future__ import annotations

UNIT = {
    "test_tiers.py",
    "test_tf_replay.py",
    "test_architecture.py",
    "test_blend.py",
    "test_limiter.py",
    "test_live_targets.py",
    "test_pairing.py",
    "test_control_verdict.py",
    "test_param_bounds.py",
    "test_robot_folders.py",
    "test_run_config.py",
    "test_crank_branch.py",
    "test_ft_sensor.py",
    "test_impedance_residual.py",
    "test_link_placement.py",
    "test_model.py",
    "test_perturb.py",
    "test_projection.py",
    "test_pose_task.py",
    "test_series_commands.py",
    "test_shm.py",
    "test_target_path.py",
    "test_targets.py",
    "test_task_metrics.py",
    "test_task_trajectory.py",
    "test_tasks.py",
    "test_transforms.py",
    "test_world.py",
    "test_world_arms.py",
    "test_world_features.py",
    "test_world_ft.py",
    "test_arm.py",
    "test_environment_bodies.py",
    "test_sensors.py",
    "test_disturbance.py",
    "test_weighted_joints.py",
}
NODE = {
    "test_cdr.py",
    "test_folder_defaults.py",
    "test_param_schema.py",
    "test_controller_arms.py",
    "test_controller_node.py",
    "test_diagnostics.py",
    "test_diagnostics_levels.py",
    "test_force_filter_frame.py",
    "test_forward_late_answers.py",
    "test_forward_effort.py",
    "test_ft_tare.py",
    "test_sim_node.py",
    "test_sim_node_arms.py",
    "test_wrench_pairing.py",
}
TIERS = ("unit", "node", "system")

# Tests whose subject is a wall-clock timing (realtime runs, a watchdog or a lockstep
# deadline measured in wall time, deadline-miss shares, the machine's idle states): they
# run alone after the parallel part of ``make test`` (marker ``serial``), so the other
# runs of the suite take no CPU from them. A file, or a file's tests by name prefix.
SERIAL = {
    "test_diagnostics_levels.py",  # levels from rates over wall-clock windows
    # the lags of a realtime run against its simulator's count (the file's other tests are
    # planned margins and a lockstep run: no wall clock in them)
    "test_command_lag.py::test_a_realtime_run_replays_its_measured_lags",
    "test_e2e.py::test_nodes_end_with_an_orchestrator_killed_outright",
    # counts of what the live state publisher sent in a 0.6 s run (best-effort inputs, as
    # robot_state_publisher's): with a second worker loading the 2 cores it sent 16 of ~30
    # arm transforms and no target frame in one fresh-clone run, 3 target frames in
    # another; alone it sent all. A workaround: its order and load dependence is open.
    "test_live_tf.py::test_live_tf_chains_to_the_models_end_effector_and_the_simulators_crank",
    "test_faults.py::test_hostile_publisher",  # these three share a realtime system
    "test_faults.py::test_raw_bytes",
    "test_faults.py::test_parameter_abuse",
    "test_faults.py::test_killed_",
    "test_faults.py::test_hung_",
    # the simulator's realtime loop and its wall-clock command timeout; the controller's
    # tests and the refusals there have no clock but the states' stamps
    "test_forward_effort.py::test_sim_applies_",
    "test_forward_effort.py::test_sim_drops_",
    "test_forward_effort_bag.py",
    "test_forward_effort_e2e.py",
    "test_live.py",
    "test_lowlatency.py",
    # realtime runs, a lockstep deadline (missed by a pause, or by none in a healthy run);
    # the file's two tests of health's arithmetic have no run
    "test_run_health.py::test_realtime_",
    "test_run_health.py::test_normal_lockstep_",
    "test_run_health.py::test_lockstep_run_",
    # the realtime loop's rate, its watchdog and missed deadlines, a 50 ms lockstep deadline
    # (the file's other tests step in lockstep with a 5 s deadline, or make no loop)
    "test_sim_node.py::test_realtime_",
    "test_sim_node.py::test_lockstep_missed_deadline_",
    "test_sim_node.py::test_watchdog_",
    "test_sim_node.py::test_timing_log_holds_",
    "test_sim_reset.py",
    "test_stallprobe.py",
    "test_two_hosts.py",  # a probe counts what it took in while the run went on
}


def tier_of(filename: str) -> str:
    return "unit" if filename in UNIT else "node" if filename in NODE else "system"


def is_serial(nodeid: str) -> bool:
    """Whether the test ``nodeid`` (``test/<file>::<name>[params]``) runs alone."""
    name = nodeid.rsplit("/", 1)[-1]
    return any(name == s or name.startswith(s if "::" in s else s + "::") for s in SERIAL)


class WrongTier(AssertionError):
    pass


def guard(tier: str, monkeypatch) -> None:
    """Make a test of ``tier`` fail when it does what its tier excludes."""
    if tier == "system":
        return
    import subprocess

    def no_process(self, args, *a, **kw):
        raise WrongTier(
            f"a {tier}-tier test started a process ({args!r}): list its file as system "
            "in test/tiers.py"
        )

    monkeypatch.setattr(subprocess.Popen, "__init__", no_process)
    if tier == "unit":
        import rclpy

        def no_context(*a, **kw):
            raise WrongTier(
                "a unit-tier test created an rclpy Context: list its file as node (or "
                "system) in test/tiers.py"
            )

        monkeypatch.setattr(rclpy, "init", no_context)
        monkeypatch.setattr(rclpy.Context, "init", no_context)
