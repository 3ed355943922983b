"""An in-process run's memory: the values it recorded, per topic, in arrays allocated for
the whole run (:class:`Rows`), from which its metrics come by the code that computes a ROS
run's from its bag (:class:`MemoryRecording`): one metrics path, two sources. A run that
keeps no bag (``ric run --transport inproc --record metrics|none``, the studies' runs) has
its metrics from these alone."""

from __future__ import annotations

import numpy as np

import ric_msgs_py as contract


class Rows:
    """A table of float64 rows (``width`` values each) with their stamps [ns], appended in
    stamp order into arrays allocated ahead (``capacity`` rows; doubled when full): a step
    fills its row in place, nothing is built per step."""

    def __init__(self, width: int, capacity: int) -> None:
        self.values = np.empty((max(1, capacity), width))
        self.stamps = np.empty(max(1, capacity), dtype=np.int64)
        self.n = 0

    def next(self, stamp_ns: int) -> np.ndarray:
        """The next row (width,), stamped ``stamp_ns``, to be filled."""
        if self.n == self.stamps.size:
            self.values = np.concatenate((self.values, np.empty_like(self.values)))
            self.stamps = np.concatenate((self.stamps, np.empty_like(self.stamps)))
        self.stamps[self.n] = stamp_ns
        row = self.values[self.n]
        self.n += 1
        return row

    def filled(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (N,) [ns], values (N, width)) of the rows appended."""
        return self.stamps[: self.n], self.values[: self.n]

    def records(self, *columns) -> list:
        """The rows as :func:`~ric_bringup.record.monitor.series_from_records` takes them:
        (stamp, then per ``columns`` entry a list of values (a slice) or the entry itself
        (names, a frame))."""
        stamps, values = self.filled()
        return [
            (int(t), *(v[c].tolist() if isinstance(c, slice) else c for c in columns))
            for t, v in zip(stamps.tolist(), values)
        ]


class MemoryRecording:
    """The values an in-process run recorded, so that its metrics come from them by the
    code that computes them from its bag (:func:`metrics`): one metrics path, two
    sources. Each topic's rows hold what its message carries (the same values, the
    writers' inputs), written per step into arrays allocated for the whole run
    (:class:`Rows`), nothing serialized, no object built per step.

    Args:
        cfg: the run's params file.
        state_names: the joints of /joint_states (ric_sim.node_io.state_names' order).
        arm: the controlled joints (the commands' names); ``task_names`` and
            ``torque_names`` those of /ric_controller/task_state and /torques.
        wrench_frame: the F/T reading's frame; ``pushes``: a disturbance is recorded.
        capacity: the run's states (rows allocated ahead; more grow the arrays).
    """

    def __init__(
        self,
        cfg: dict,
        state_names: list[str],
        arm: list[str],
        task_names: list[str],
        torque_names: list[str],
        wrench_frame: str,
        pushes: bool,
        capacity: int,
    ) -> None:
        self.cfg = cfg
        self.state_names, self.arm, self.wrench_frame = state_names, arm, wrench_frame
        self.task_names, self.torque_names = task_names, torque_names
        n, m, l3 = len(state_names), len(arm), len(task_names)
        self.states = Rows(3 * n, capacity)  # positions, velocities, efforts
        self.sensor = Rows(6, capacity)  # force, torque of the F/T reading
        self.pushes = Rows(6, capacity) if pushes else None  # the disturbance's wrench
        self.commands = Rows(m, capacity)  # the effort command
        # X, X_d, dX, Xdot, dX_d, F_task, ddX_d (each l): /task_state's values but its
        # two derived blocks (Xdot - dX_d, zeros), which the series does not take
        self.task = Rows(7 * (l3 // 3), capacity)
        self.torques = Rows(4 * m, capacity)  # the torque sent, then the law's parts
        self.forces = Rows(3, capacity)  # the filtered force the law took
        self.guard: list = []  # the /ric_controller/guard messages
        self.diagnostics: list = []  # the /diagnostics messages

    def _diagnostics(self) -> dict:
        from ..record.monitor import diag_values

        diagnostics = {}
        for msg in self.diagnostics:
            for status in msg.status:
                diagnostics[status.name] = diag_values(status)
        return diagnostics

    def records(self) -> tuple:
        """The rows of every topic as :func:`~ric_bringup.record.monitor.series_from_records`
        takes them (states, commands, task, torques, forces, sensor, pushes), as a bag's
        messages give them."""
        n, l = len(self.state_names), self.task.values.shape[1] // 7
        states = self.states.records(
            self.state_names, slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
        )
        tv = self.task.filled()[1]
        x, x_d, dx, xdot, dx_d, f_task, ddx_d = (tv[:, k * l : (k + 1) * l] for k in range(7))
        # /task_state: (X, X_d, dX), (Xdot, dX_d, Xdot - dX_d), (F_task, ddX_d, 0)
        pos = np.concatenate((x, x_d, dx), axis=1)
        vel = np.concatenate((xdot, dx_d, xdot - dx_d), axis=1)
        eff = np.concatenate((f_task, ddx_d, np.zeros_like(f_task)), axis=1)
        task = [
            (int(t), self.task_names, a.tolist(), b.tolist(), c.tolist())
            for t, a, b, c in zip(self.task.filled()[0].tolist(), pos, vel, eff)
        ]
        return (
            states,
            self.commands.records(self.arm, slice(None)),
            task,
            self.torques.records(self.torque_names, slice(None)),
            self.forces.records(slice(None)),
            self.sensor.records(slice(None), self.wrench_frame),
            [] if self.pushes is None else self.pushes.records(slice(None)),
        )

    def series(self) -> dict:
        """The run's arrays, as :func:`~ric_bringup.record.monitor.series_from_records` gives them
        from the rows of :meth:`records` (the diagnostics the last status of each name, as
        a bag's are read), taken from the arrays directly: their rows are the simulator's
        states one per stamp, in order, nothing to drop. A run with a non-finite state
        (which that function leaves out) goes through it."""
        from ..record.monitor import series_from_records

        diagnostics = self._diagnostics()
        stamps, values = self.states.filled()
        if not stamps.size or not np.isfinite(values).all():
            states, commands, task, torques, forces, sensor, pushes = self.records()
            return series_from_records(
                states, commands, task, torques, forces, diagnostics, sensor, pushes
            )
        s: dict = {"diagnostics": diagnostics}
        names, n = self.state_names, len(self.state_names)
        arm = [i for i, name in enumerate(names) if name != contract.CRANK_JOINT]
        s["joint_names"] = [names[i] for i in arm]
        s["state_t"] = stamps * 1e-9
        s["q"] = values[:, arm]
        s["dq"] = values[:, [n + i for i in arm]]
        s["effort"] = values[:, [2 * n + i for i in arm]]
        s["crank"] = (
            values[:, names.index(contract.CRANK_JOINT)].copy()
            if contract.CRANK_JOINT in names
            else np.zeros(len(stamps))
        )
        t, v = self.commands.filled()
        if t.size:
            s["cmd_t"], s["cmd_effort"] = t * 1e-9, v.copy()
        t, v = self.task.filled()
        if t.size:
            l = v.shape[1] // 7
            s["task_names"] = self.task_names[:l]
            s["task_t"] = t * 1e-9
            for k, key in enumerate(("x", "x_d", "dx", "xdot", "dx_d", "f_task", "ddx_d")):
                s[key] = v[:, k * l : (k + 1) * l].copy()
        t, v = self.torques.filled()
        if t.size:
            m = v.shape[1] // 4
            s["torque_t"] = t * 1e-9
            for k, part in enumerate(("tau", "tau_effector", "tau_comp", "tau_joint")):
                s[part] = v[:, k * m : (k + 1) * m].copy()
        for rows, t_key, key in (
            (self.forces, "force_t", "force"),
            (self.sensor, "ft_t", "ft"),
            (self.pushes, "push_t", "push"),
        ):
            if rows is not None and rows.n:
                t, v = rows.filled()
                s[t_key], s[key] = t * 1e-9, v.copy()
                if key == "ft":
                    s["ft_frame"] = self.wrench_frame
        return s
