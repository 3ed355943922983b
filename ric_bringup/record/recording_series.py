"""A recorded run's messages cut into stretches: at every reset (the stamps go back)
and every accepted parameter change (:func:`split_recording`); and the parameters a
recording carries (:func:`recording_params`)."""

from __future__ import annotations

import math

import ric_msgs_py as contract

PARAMETER_NODES = {
    f"/{contract.CONTROLLER_NODE}": "ric_controller",
    f"/{contract.SIM_NODE}": "ric_sim",
}


def _stamp(msg) -> int:
    return contract.stamp_to_ns(msg.header.stamp)


def state_resets(states: list) -> list[tuple[int, int]]:
    """(log time ns, stamp ns reached before it) of every reset in the recorded states
    (in the order they were recorded): the stamps go back and the next state goes on from
    there. A lone state stamped in the past (a stray or forged message, followed by the
    run's own next state) is no reset."""
    out, newest = [], -1
    for k, (log, msg) in enumerate(states):
        s = _stamp(msg)
        if s < newest:
            nxt = _stamp(states[k + 1][1]) if k + 1 < len(states) else s
            if s <= nxt < newest:
                out.append((log, newest))
                newest = s
        else:
            newest = s
    return out


def _epoch_of(log: int, stamp: int, reset_logs: list, epoch_states: list) -> int:
    """The epoch (0: before the first reset) a message logged at ``log`` with ``stamp``
    belongs to: the one its log time falls in, unless no state of that epoch so new had
    been recorded yet (an answer to a state of the epoch before, recorded late)."""
    import bisect

    j = bisect.bisect_right(reset_logs, log)
    while j > 0:
        logs, stamps = epoch_states[j]
        i = bisect.bisect_right(logs, log)
        if i and stamps[i - 1] >= stamp:
            break
        j -= 1
    return j


def split_recording(msgs: dict) -> tuple[list[dict], list[dict], list[dict]]:
    """The recorded run cut at every reset and every accepted parameter change.

    ``msgs``: {topic: [(log time ns, message), ...]} with the step topics and
    /parameter_events. Returns (events, segments, initial): each event {"kind": "reset" |
    "parameters", "t_s": simulation time it happened at, "epoch", and for a change "node"
    and "changes" {name: value}}; each segment {"epoch", "t_start_s", "t_end_s",
    "started_by", "msgs": its messages}. Epoch k is the run after its k-th reset. A change
    is placed at the newest state recorded before it (a few steps after the node took it,
    the time its event takes to reach the recorder); changes before the first state
    (``initial``, events as above) are part of the starting parameters and cut nothing."""
    import bisect

    from rclpy.parameter import parameter_value_to_python

    from .monitor import STEP_TOPICS

    states = msgs.get(contract.JOINT_STATES, [])
    resets = state_resets(states)
    reset_logs = [log for log, _ in resets]
    epoch_states = [([], []) for _ in range(len(resets) + 1)]
    for log, msg in states:
        logs, stamps = epoch_states[bisect.bisect_right(reset_logs, log)]
        if not stamps or _stamp(msg) >= stamps[-1]:  # a stray past stamp joins nothing
            logs.append(log)
            stamps.append(_stamp(msg))
    events = [
        {"kind": "reset", "t_s": newest * 1e-9, "epoch": j + 1}
        for j, (_, newest) in enumerate(resets)
    ]
    cuts = [[] for _ in epoch_states]  # per epoch: (stamp ns, event)
    initial: list[dict] = []
    for log, ev in msgs.get("/parameter_events", []):
        node = PARAMETER_NODES.get(ev.node)
        if node is None or not ev.changed_parameters:
            continue
        changes = {p.name: parameter_value_to_python(p.value) for p in ev.changed_parameters}
        j = bisect.bisect_right(reset_logs, log)
        logs, stamps = epoch_states[j]
        i = bisect.bisect_right(logs, log)
        event = {"kind": "parameters", "node": node, "changes": changes, "epoch": j}
        if i == 0 and j == 0:
            initial.append(event)
            continue
        t = stamps[i - 1] if i else 0
        event["t_s"] = t * 1e-9
        events.append(event)
        cuts[j].append((t, event))
    events.sort(key=lambda e: (e["epoch"], e["kind"] != "reset", e["t_s"]))
    segments = []
    for j, (_logs, stamps) in enumerate(epoch_states):
        bounds = [(0 if j else -1, "reset" if j else "start", [])]
        for t, ev in sorted(cuts[j], key=lambda c: c[0]):
            if bounds[-1][0] == t:
                bounds[-1][2].append(ev)
            else:
                bounds.append((t, "parameters", [ev]))
        for k, (t0, why, evs) in enumerate(bounds):
            t1 = bounds[k + 1][0] if k + 1 < len(bounds) else math.inf
            segments.append(
                {
                    "epoch": j,
                    "t_start_s": max(t0, 0) * 1e-9,
                    "t_end_s": (t1 if t1 < math.inf else (stamps[-1] if stamps else 0)) * 1e-9,
                    "started_by": why,
                    "_from": t0,
                    "_to": t1,
                    "_events": evs,
                    "msgs": {},
                }
            )
    for topic in STEP_TOPICS:
        for log, msg in msgs.get(topic, []):
            stamp = _stamp(msg)
            j = _epoch_of(log, stamp, reset_logs, epoch_states)
            for seg in segments:
                # a change cuts at its state: that state belongs to the segment after it
                if (
                    seg["epoch"] == j
                    and seg["_from"] <= stamp
                    and (stamp < seg["_to"] or seg["_to"] == math.inf)
                ):
                    seg["msgs"].setdefault(topic, []).append((log, msg))
                    break
    for seg in segments:
        seg["changes"] = {}
        for ev in seg.pop("_events"):
            seg["changes"].setdefault(ev["node"], {}).update(ev["changes"])
        del seg["_from"], seg["_to"]
    return events, segments, initial


def recording_params(meta: dict, params_file: dict | None, path) -> dict:
    """The params file of a recorded run: the one in its metadata (``ric run`` writes it
    there), or ``params_file`` for a recording that carries none (a bag recorded with
    ``ros2 bag record``, say). ValueError when both are there: the recording's own are
    the run's."""
    own = meta.get("params")
    if params_file is not None and own:
        raise ValueError(
            f"{path} carries its run's own parameters; a scenario or config is "
            "for a recording without them"
        )
    return params_file if params_file is not None else (own or {})
