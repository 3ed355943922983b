"""Reading serialized messages (ric_msgs_py.cdr) against rclpy's own serializer, and
hostile bytes: a bad buffer is a ContractError, never another exception."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import parse_wrench_cdr
from rclpy.serialization import serialize_message

import ric_msgs_py as contract
import ric_msgs_py.contract as contract_module
from ric_msgs_py import cdr

ARM = ["joint1", "joint2", "joint3", "joint4"]
finite = st.floats(-1e3, 1e3, allow_nan=False)
any_float = st.floats(allow_nan=True, allow_infinity=True)
names = st.lists(
    st.text(st.characters(codec="utf-8", exclude_characters="\x00"), min_size=1, max_size=20),
    max_size=8,
)


@settings(max_examples=200, deadline=None)
@given(
    stamp=st.integers(0, 2**40),
    frame=st.sampled_from(["", "world", "base_link"]),
    names=names,
    data=st.data(),
)
def test_joint_state_fields_equal_rclpy_serialization(stamp, frame, names, data):
    n = len(names)
    pos, vel = (data.draw(st.lists(any_float, min_size=n, max_size=n)) for _ in range(2))
    eff = data.draw(st.lists(any_float, max_size=n))
    msg = contract.joint_state_msg(stamp, names, pos, vel, eff)
    msg.header.frame_id = frame
    got = cdr.joint_state_fields(serialize_message(msg))
    assert got[0] == stamp and got[1] == frame and got[2] == names
    for a, b in zip(got[3:], (pos, vel, eff)):
        np.testing.assert_array_equal(a, np.array(b, dtype=float))


@settings(max_examples=100, deadline=None)
@given(
    stamp=st.integers(0, 2**40),
    force=st.lists(any_float, min_size=3, max_size=3),
    torque=st.lists(any_float, min_size=3, max_size=3),
)
def test_wrench_fields_equal_rclpy_serialization(stamp, force, torque):
    got = cdr.wrench_fields(serialize_message(contract.wrench_msg(stamp, force, torque)))
    assert got[0] == stamp and got[1] == contract.WORLD_FRAME
    np.testing.assert_array_equal(got[2], force)
    np.testing.assert_array_equal(got[3], torque)


@settings(max_examples=100, deadline=None)
@given(
    q=st.lists(finite, min_size=5, max_size=5),
    dq=st.lists(finite, min_size=5, max_size=5),
    order=st.permutations(range(5)),
)
def test_cdr_parsers_agree_with_the_message_parsers(q, dq, order):
    all_names = ARM + [contract.CRANK_JOINT]
    msg = contract.joint_state_msg(123, [all_names[i] for i in order], q, dq, [0.0] * 5)
    stamp, *parsed = contract.parse_joint_state_cdr(serialize_message(msg), ARM)
    assert stamp == 123
    for a, b in zip(parsed, contract.parse_joint_state(msg, ARM)):
        np.testing.assert_array_equal(a, b)
    cmd = contract.effort_command_msg(7, [ARM[i] for i in order if i < 4], q[:4])
    stamp, tau = contract.parse_effort_command_cdr(serialize_message(cmd), ARM)
    assert stamp == 7
    np.testing.assert_array_equal(tau, contract.parse_effort_command(cmd, ARM))


@pytest.mark.parametrize(
    "values, kind",
    [
        ([math.nan, 0, 0, 0], "non_finite"),
        ([math.inf, 0, 0, 0], "non_finite"),
        ([1e9, 0, 0, 0], "out_of_range"),
    ],
)
def test_cdr_command_checks_are_the_same(values, kind):
    data = serialize_message(contract.effort_command_msg(1, ARM, values))
    with pytest.raises(contract.ContractError) as e:
        contract.parse_effort_command_cdr(data, ARM)
    assert e.value.kind == kind


def test_cdr_wrench_in_another_frame_is_refused():
    data = serialize_message(contract.wrench_msg(1, (0, 0, 0), frame="tool0"))
    with pytest.raises(contract.ContractError) as e:
        parse_wrench_cdr(data)
    assert e.value.kind == "frame"


VALID = serialize_message(
    contract.joint_state_msg(5, ARM + [contract.CRANK_JOINT], [0.1] * 5, [0.2] * 5, [0.3] * 5)
)


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(0, len(VALID) - 1))
def test_truncated_state_is_malformed(cut):
    with pytest.raises(contract.ContractError) as e:
        contract.parse_joint_state_cdr(VALID[:cut], ARM)
    assert e.value.kind == "malformed"


@settings(max_examples=500, deadline=None)
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.builds(
            lambda i, b: VALID[:i] + b + VALID[i + len(b) :],
            st.integers(0, len(VALID)),
            st.binary(min_size=1, max_size=8),
        ),
    )
)
def test_garbage_is_refused_or_read_never_crashes(data):
    c = contract
    for parse, limits in (
        (
            lambda d: c.parse_joint_state_cdr(d, ARM),
            (c.MAX_ABS_POSITION, c.MAX_ABS_VELOCITY, np.inf),
        ),  # a state's effort: finite
        (lambda d: c.parse_effort_command_cdr(d, ARM), (c.MAX_ABS_EFFORT,)),
        (parse_wrench_cdr, (c.MAX_ABS_FORCE,)),
        (  # the torque too, where the controller takes it (ft.use_torque)
            lambda d: (lambda o: (o[0], o[2], o[3]))(
                c.parse_wrench6_in_frame_cdr(d, frozenset({c.WORLD_FRAME}))
            ),
            (c.MAX_ABS_FORCE, c.MAX_ABS_TORQUE),
        ),
    ):
        try:
            out = parse(data)
        except contract.ContractError:
            continue
        # whatever is accepted passed every check: finite values within the limits
        assert len(out) == len(limits) + 1
        for arr, limit in zip(out[1:], limits):
            assert np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= limit)


def _outcome(parse, data):
    """What ``parse(data)`` gives: ("ok", values...) or ("refused", kind)."""
    try:
        out = parse(data)
    except contract.ContractError as e:
        return ("refused", e.kind)
    return ("ok", out[0], *(np.asarray(a).tolist() for a in out[1:]))


PARSERS = {
    "state": lambda d: contract.parse_joint_state_cdr(d, ARM),
    "command": lambda d: contract.parse_effort_command_cdr(d, ARM),
    "wrench": parse_wrench_cdr,
}


@settings(max_examples=200, deadline=None)
@given(
    rows=st.lists(
        st.lists(st.one_of(finite, any_float, st.just(1e9)), min_size=15, max_size=15),
        min_size=2,
        max_size=6,
    ),
    order=st.permutations(range(5)),
    with_effort=st.booleans(),
)
def test_a_publishers_next_messages_read_as_a_full_parse_reads_them(rows, order, with_effort):
    """After the first message of a publisher, the next ones take the short read of the
    same layout: what it gives, or refuses, is what the message-object parser does."""
    all_names = ARM + [contract.CRANK_JOINT]
    names = [all_names[i] for i in order]
    for k, row in enumerate(rows):
        msg = contract.joint_state_msg(
            k, names, row[:5], row[5:10], row[10:] if with_effort else []
        )
        try:
            want = ("ok", k, *(a.tolist() for a in contract.parse_joint_state(msg, ARM)))
        except contract.ContractError as e:
            want = ("refused", e.kind)
        assert _outcome(PARSERS["state"], serialize_message(msg)) == want
        cmd = contract.effort_command_msg(k, [n for n in names if n in ARM], row[:4])
        try:
            want = ("ok", k, contract.parse_effort_command(cmd, ARM).tolist())
        except contract.ContractError as e:
            want = ("refused", e.kind)
        assert _outcome(PARSERS["command"], serialize_message(cmd)) == want


def test_the_next_message_of_a_publisher_is_not_parsed_again(monkeypatch):
    writer = cdr.JointStateWriter(ARM + [contract.CRANK_JOINT])
    first = writer.write(1, [0.1] * 5, [0.2] * 5, [0.3] * 5)
    contract.parse_joint_state_cdr(first, ARM)

    def full_parse(*_):
        raise AssertionError("parsed in full")

    monkeypatch.setattr(cdr, "joint_state_fields", full_parse)
    stamp, q, dq, eff = contract.parse_joint_state_cdr(
        writer.write(2_000_000_001, [1, 2, 3, 4, 5], [6, 7, 8, 9, 10], [0] * 5), ARM
    )
    assert stamp == 2_000_000_001
    assert q.tolist() == [1, 2, 3, 4] and dq.tolist() == [6, 7, 8, 9]


def test_the_next_wrench_of_a_publisher_is_not_parsed_again(monkeypatch):
    writer = cdr.WrenchWriter(contract.WORLD_FRAME)
    parse_wrench_cdr(writer.write(1, (0.1, 0.2, 0.3)))

    def full_parse(*_):
        raise AssertionError("parsed in full")

    monkeypatch.setattr(cdr, "wrench_fields", full_parse)
    stamp, force = parse_wrench_cdr(writer.write(2_000_000_001, (4.0, -5.0, 6.0)))
    assert stamp == 2_000_000_001 and force.tolist() == [4.0, -5.0, 6.0]


@settings(max_examples=200, deadline=None)
@given(
    rows=st.lists(
        st.tuples(st.one_of(finite, any_float, st.just(1e9)), finite, finite),
        min_size=2,
        max_size=6,
    ),
    frames=st.lists(st.sampled_from(["world", "world", "base_link"]), min_size=6, max_size=6),
)
def test_a_publishers_next_wrenches_read_as_a_full_parse_reads_them(rows, frames):
    """As for states: after a publisher's first wrench, what the short read gives or
    refuses is what the message-object parser does (another frame among them too)."""
    for k, (force, frame) in enumerate(zip(rows, frames)):
        msg = contract.wrench_msg(k, force, frame=frame)
        try:
            want = ("ok", k, contract.parse_wrench(msg).tolist())
        except contract.ContractError as e:
            want = ("refused", e.kind)
        assert _outcome(PARSERS["wrench"], serialize_message(msg)) == want


COMMAND = serialize_message(contract.effort_command_msg(5, ARM, [1.0, 2.0, 3.0, 4.0]))
WRENCH = serialize_message(contract.wrench_msg(7, (1.0, -2.0, 3.0), (0.5, 0.0, -0.5)))


@settings(max_examples=500, deadline=None)
@given(which=st.sampled_from(["state", "command", "wrench"]), data=st.data())
def test_a_changed_byte_reads_as_a_full_parse_reads_it(which, data):
    """Any byte of a learned layout changed: the short read agrees with a full parse."""
    valid = {"state": VALID, "command": COMMAND, "wrench": WRENCH}[which]
    at = data.draw(st.integers(0, len(valid) - 1))
    byte = data.draw(st.integers(0, 255))
    changed = valid[:at] + bytes([byte]) + valid[at + 1 :]
    parse = PARSERS[which]
    contract_module._layouts.clear()
    parse(valid)  # the layout of the publisher's first message
    short = _outcome(parse, changed)
    contract_module._layouts.clear()
    assert short == _outcome(parse, changed)


@settings(max_examples=200, deadline=None)
@given(values=st.lists(st.one_of(finite, any_float), max_size=12), limit=finite)
def test_the_per_step_reduction_equals_numpys_all(values, limit):
    from ric_msgs_py.fastnp import all_true

    mask = np.abs(np.array(values, dtype=float)) <= limit  # NaN compares False
    assert all_true(mask) == bool(mask.all())
