"""How the nodes describe their parameters: one table of specs per node, declared with
type, description and range, so ``ros2 param describe`` tells a user what each means and
what it accepts, and bad values are refused with a reason naming the parameter."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING,
    "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
}


class ParameterConfigError(ValueError):
    """A parameter value that the node cannot start with; the message names it."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"parameter {name!r}: {reason}")
        self.name = name
        self.reason = reason


@dataclass(frozen=True)
class ParamSpec:
    """One parameter.

    Attributes:
        name: full parameter name (dots for groups, e.g. ``crank.radius``).
        default: default value; its type is the parameter's type (a list means float[]).
        description: what it means, with its unit.
        low, high: inclusive range for scalars (None: unbounded).
        choices: allowed strings (checked by the node; listed in the description).
        length: required length of an array, or None; ``allow_empty`` admits [] too.
        read_only: cannot be changed after start.
    """

    name: str
    default: object
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    length: int | None = None
    allow_empty: bool = False
    read_only: bool = False
    kind: object = field(init=False)

    def __post_init__(self) -> None:
        kind = "float[]" if isinstance(self.default, (list, tuple)) else type(self.default)
        object.__setattr__(self, "kind", kind)

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += f" One of: {', '.join(self.choices)}."
        if self.length is not None:
            text += f" {self.length} values" + (" (leave unset for the default)."
                                                 if self.allow_empty else ".")
        d = ParameterDescriptor(description=text, type=_TYPES[self.kind],
                                read_only=self.read_only)
        if self.kind is float and (self.low is not None or self.high is not None):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(-math.inf if self.low is None else self.low),
                to_value=float(math.inf if self.high is None else self.high), step=0.0)]
        if self.kind is int and (self.low is not None or self.high is not None):
            d.integer_range = [IntegerRange(
                from_value=int(-2**62 if self.low is None else self.low),
                to_value=int(2**62 if self.high is None else self.high), step=1)]
        return d

    def check(self, value) -> str | None:
        """Why ``value`` is not acceptable, or None."""
        if self.kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"expected a number, got {value!r}"
            if not math.isfinite(value):
                return f"must be finite, got {value!r}"
            if self.low is not None and value < self.low or \
                    self.high is not None and value > self.high:
                return f"must be in [{self.low}, {self.high}], got {value!r}"
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"expected an integer, got {value!r}"
            if self.low is not None and value < self.low or \
                    self.high is not None and value > self.high:
                return f"must be in [{self.low}, {self.high}], got {value!r}"
        elif self.kind is str:
            if not isinstance(value, str):
                return f"expected a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"must be one of {list(self.choices)}, got {value!r}"
        elif self.kind is bool:
            if not isinstance(value, bool):
                return f"expected true or false, got {value!r}"
        else:
            try:
                values = [float(v) for v in value]
            except (TypeError, ValueError):
                return f"expected a list of numbers, got {value!r}"
            if not all(math.isfinite(v) for v in values):
                return f"must be finite, got {list(value)!r}"
            if self.length is not None and len(values) != self.length and \
                    not (self.allow_empty and len(values) == 0):
                return f"needs {self.length} values, got {len(values)}"
            if self.low is not None and any(v < self.low for v in values):
                return f"every value must be >= {self.low}, got {list(value)!r}"
        return None


def declare(node, specs) -> dict:
    """Declare every spec on ``node`` and return {name: value}. Values from a params file
    are checked; a bad one raises :class:`ParameterConfigError` naming it."""
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)

    values = {}
    for spec in specs:
        default = list(map(float, spec.default)) if spec.kind == "float[]" else spec.default
        if default == [] and spec.kind == "float[]":
            # An empty list has no element type in ROS 2: declare the type, leave it unset.
            from rclpy.parameter import Parameter

            default = Parameter.Type.DOUBLE_ARRAY
        try:
            p = node.declare_parameter(spec.name, default, spec.descriptor())
        except InvalidParameterTypeException as exc:
            raise ParameterConfigError(spec.name, f"wrong type ({exc})") from None
        except InvalidParameterValueException as exc:
            got = re.search(r"value: ([^:]+)", str(exc))
            raise ParameterConfigError(
                spec.name, f"must be in [{spec.low}, {spec.high}]"
                + (f", got {got.group(1)}" if got else "")) from None
        value = p.value
        if spec.kind == "float[]":
            value = [] if value is None else list(value)
        reason = spec.check(value)
        if reason:
            raise ParameterConfigError(spec.name, reason)
        values[spec.name] = value
    return values
