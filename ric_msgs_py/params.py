"""How the nodes describe their parameters: one table of specs per node, declared with
type, description, range and constraints, so ``ros2 param describe`` tells a user what
each means and what it accepts, and bad values are refused with a reason naming the
parameter. Every parameter holds a value, also those whose default the node computes at
start (:func:`fill_defaults`), so ``ros2 param get/dump`` show the values in use.

The tables are data: each node's parameter schema (YAML, :func:`load_schema`) gives every
parameter's type, default or the rule that computes it, description and validation."""

from __future__ import annotations

import math
import re
import weakref
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

# Type names as ``ros2 param describe`` prints them.
TYPE_NAMES = {
    bool: "boolean",
    int: "integer",
    float: "double",
    str: "string",
    "float[]": "double array",
    "str[]": "string array",
}
_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
    "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "str[]": ParameterType.PARAMETER_STRING_ARRAY,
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
        low, high: inclusive range for scalars, the bounds of every element for an
            array (None: unbounded).
        low_exclusive: ``low`` itself is refused (a value must be above it): the law
            refuses a zero weight or target inertia, so their bound is ``> 0``. For an
            array's elements (a schema refuses it for a scalar, whose ROS range is
            inclusive).
        choices: allowed strings (checked by the node; in the descriptor's constraints).
        length: required length of an array, or None; ``allow_empty`` admits [] too
            (meaning: the default).
        read_only: cannot be changed after start.
        strings: an array of strings (names), not of numbers.
        computed: for an array whose default the node computes at start (``default`` is
            then []): what that default is, e.g. "the initial joint angles". The node
            declares it with :func:`declare` and gives it its value with
            :func:`fill_defaults`.
        source: where ``default`` comes from when a folder gave it (a schema rule: "robot
            planar4's frames.tip"); "": the schema's own value.
        required: why there is no default (a rule found none: a URDF of no robot
            folder); the parameter must then be given, and :func:`declare` refuses it
            unset with this reason. ``default`` is then a placeholder of its type.
    """

    name: str
    default: Any  # bool | int | float | str | list, the parameter's type
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    length: int | None = None
    allow_empty: bool = False
    read_only: bool = False
    computed: str = ""
    strings: bool = False
    low_exclusive: bool = False
    source: str = ""
    required: str = ""
    kind: object = field(init=False)

    def __post_init__(self) -> None:
        kind = "float[]" if isinstance(self.default, (list, tuple)) else type(self.default)
        if self.strings:
            kind = "str[]"
        object.__setattr__(self, "kind", kind)

    def constraints(self) -> str:
        """What the value must be beyond its type and range fields, as
        ``additional_constraints`` says it (choices, array length, element bounds)."""
        if self.choices:
            return "one of: " + ", ".join(self.choices)
        if self.kind == "str[]":
            return "names" + ("" if self.length is None else f", {self.length} of them")
        if self.kind != "float[]":
            return ""
        parts = [f"{self.length} finite values" if self.length is not None else "finite values"]
        if self.low is not None and self.high is not None:
            parts.append(f"each in {self.accepts_range()}")
        elif self.low is not None:
            parts.append(f"each {'>' if self.low_exclusive else '>='} {self.low:g}")
        elif self.high is not None:
            parts.append(f"each <= {self.high:g}")
        if self.allow_empty:
            parts.append("[] stands for the default")
        return ", ".join(parts)

    def default_text(self) -> str:
        """The default as a table shows it (with where it comes from, a folder's)."""
        if self.computed:
            return self.computed
        if self.required:
            return "none: must be given"
        if self.source:
            return f"{self.value_text()} ({self.source})"
        return self.value_text()

    def value_text(self) -> str:
        """The default's value as a table shows it."""
        if self.kind == "float[]":
            return "[" + ", ".join(f"{v:g}" for v in self.default) + "]"
        if isinstance(self.default, str):
            return self.default or '""'
        return f"{self.default:g}" if isinstance(self.default, float) else str(self.default)

    def accepts_text(self) -> str:
        """What the parameter accepts, as a table shows it: the choices, the range or the
        array's constraints."""
        if self.choices:
            return " | ".join(self.choices)
        if self.kind in ("float[]", "str[]"):
            return self.constraints()
        if self.low is None and self.high is None:
            return ""
        return self.accepts_range()

    def accepts_range(self) -> str:
        """The range as a table shows it: [low, high], (low, high] where low is excluded,
        an end left empty where unbounded."""
        lo = "" if self.low is None else f"{self.low:g}"
        hi = "" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.low_exclusive else '['}{lo}, {hi}]"

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.computed:
            text += f" Default, computed at start: {self.computed}."
        elif self.required:
            text += f" No default for this arm: {self.required}."
        elif self.source:
            text += f" Default here: {self.value_text()} ({self.source})."
        # Array bounds go in additional_constraints only: ROS's range fields are for scalars
        # (rclpy applies floating_point_range to a double, never to a double array).
        d = ParameterDescriptor(
            description=text,
            type=_TYPES[self.kind],
            read_only=self.read_only,
            additional_constraints=self.constraints(),
        )
        if self.kind is float and (self.low is not None or self.high is not None):
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(-math.inf if self.low is None else self.low),
                    to_value=float(math.inf if self.high is None else self.high),
                    step=0.0,
                )
            ]
        if self.kind is int and (self.low is not None or self.high is not None):
            d.integer_range = [
                IntegerRange(
                    from_value=int(-(2**62) if self.low is None else self.low),
                    to_value=int(2**62 if self.high is None else self.high),
                    step=1,
                )
            ]
        return d

    def _below(self, value) -> bool:
        """``value`` is under the lower bound (or on it, where it is exclusive)."""
        if self.low is None:
            return False
        return value <= self.low if self.low_exclusive else value < self.low

    def _out_of_range(self, value) -> str | None:
        """Why the number ``value`` is outside [low, high] ((low, high]), or None."""
        if self._below(value) or self.high is not None and value > self.high:
            lo = "(" if self.low_exclusive else "["
            return f"must be in {lo}{self.low}, {self.high}], got {value!r}"
        return None

    def _wrong_length(self, n: int, what: str) -> str | None:
        """Why ``n`` ``what`` (names, values) are not the array's length, or None."""
        if self.length is not None and n != self.length and not (self.allow_empty and n == 0):
            return f"needs {self.length} {what}, got {n}"
        return None

    def check(self, value) -> str | None:
        """Why ``value`` is not acceptable, or None."""
        if self.kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f"expected a number, got {value!r}"
            if not math.isfinite(value):
                return f"must be finite, got {value!r}"
            return self._out_of_range(value)
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                return f"expected an integer, got {value!r}"
            return self._out_of_range(value)
        elif self.kind is str:
            if not isinstance(value, str):
                return f"expected a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"must be one of {list(self.choices)}, got {value!r}"
        elif self.kind is bool:
            if not isinstance(value, bool):
                return f"expected true or false, got {value!r}"
        elif self.kind == "str[]":
            if isinstance(value, str) or not all(isinstance(v, str) for v in value):
                return f"expected a list of names, got {value!r}"
            return self._wrong_length(len(value), "names")
        else:
            try:
                values = [float(v) for v in value]
            except (TypeError, ValueError):
                return f"expected a list of numbers, got {value!r}"
            if not all(math.isfinite(v) for v in values):
                return f"must be finite, got {list(value)!r}"
            wrong = self._wrong_length(len(values), "values")
            if wrong:
                return wrong
            if any(self._below(v) for v in values):
                op = ">" if self.low_exclusive else ">="
                return f"every value must be {op} {self.low}, got {list(value)!r}"
            if self.high is not None and any(v > self.high for v in values):
                return f"every value must be <= {self.high}, got {list(value)!r}"
        return None


def _parameter_type(kind):
    """rclpy's Parameter.Type of a ParamSpec's ``kind``."""
    from rclpy.parameter import Parameter

    return {
        bool: Parameter.Type.BOOL,
        int: Parameter.Type.INTEGER,
        float: Parameter.Type.DOUBLE,
        str: Parameter.Type.STRING,
        "float[]": Parameter.Type.DOUBLE_ARRAY,
        "str[]": Parameter.Type.STRING_ARRAY,
    }[kind]


def declare(node, specs) -> dict:
    """Declare every spec on ``node`` and return {name: value}. Values from a params file
    are checked; a bad one raises :class:`ParameterConfigError` naming it.

    A ``computed`` spec given no value (or []) is [] here, declared by type only and, for
    now, writable: :func:`fill_defaults` must give it the node's value before the node
    serves its parameters (rclpy's GetParameters answers nothing at all to a request that
    names a parameter without a value, and ``ros2 param dump`` names them all)."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    values = {}
    for spec in specs:
        default = list(map(float, spec.default)) if spec.kind == "float[]" else spec.default
        descriptor = spec.descriptor()
        if spec.computed:
            # An empty list has no element type in ROS 2: the type now, the value later.
            default = (
                Parameter.Type.STRING_ARRAY if spec.kind == "str[]" else Parameter.Type.DOUBLE_ARRAY
            )
            descriptor.read_only = False  # until fill_defaults has set it
        elif spec.required:  # the type only: a value given, or none at all
            default = _parameter_type(spec.kind)
        try:
            p = node.declare_parameter(spec.name, default, descriptor)
        except InvalidParameterTypeException as exc:
            raise ParameterConfigError(spec.name, f"wrong type ({exc})") from None
        except InvalidParameterValueException as exc:
            got = re.search(r"value: ([^:]+)", str(exc))
            raise ParameterConfigError(
                spec.name,
                f"must be in [{spec.low}, {spec.high}]" + (f", got {got.group(1)}" if got else ""),
            ) from None
        value = p.value
        if spec.required and (value is None or value == [] or value == ""):
            raise ParameterConfigError(spec.name, spec.required)
        if spec.kind in ("float[]", "str[]"):
            value = [] if value is None else list(value)
        reason = spec.check(value)
        if reason:
            raise ParameterConfigError(spec.name, reason)
        values[spec.name] = value
    _accept_numbers_as_text(node, specs)
    return values


# node -> {name: kind} of its double and double-array parameters
_NUMBER_PARAMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _accept_numbers_as_text(node, specs) -> None:
    """A string given for a double or double-array parameter of ``specs`` that reads as
    numbers becomes them, before rclpy's type check. Why: ``ros2 param set`` and
    ``ros2 param load`` type a value by its YAML 1.1 text, where ``1e-06`` (how Python
    writes 0.000001, and so how ``ros2 param load`` re-reads a dump's ``1.0e-06``) is a
    string, and the parameter would be refused for its type.

    One pre-set callback per node, however often :func:`declare` is called: rclpy joins
    the lists that several pre-set callbacks return, so a second one would repeat every
    parameter of the request."""
    kinds = _NUMBER_PARAMS.get(node)
    if kinds is None:
        kinds = _NUMBER_PARAMS[node] = {}
        node.add_pre_set_parameters_callback(_numbers_from_text(kinds))
    kinds.update({s.name: s.kind for s in specs if s.kind in (float, "float[]")})


def _numbers_from_text(kinds: dict):
    from rclpy.parameter import Parameter

    def convert(p):
        text = p.value.strip()
        try:
            if kinds[p.name] is float:
                return Parameter(p.name, Parameter.Type.DOUBLE, float(text))
            if text.startswith("[") and text.endswith("]") and text[1:-1].strip():
                return Parameter(
                    p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in text[1:-1].split(",")]
                )
        except ValueError:
            pass
        return p  # refused by rclpy for its type, as it was

    def callback(params):
        return [
            convert(p) if p.name in kinds and p.type_ == Parameter.Type.STRING else p
            for p in params
        ]

    return callback


def fill_defaults(node, specs, values: dict, defaults: dict) -> dict:
    """Give each ``computed`` spec among ``specs`` that has no value yet (none given, or
    []) the value the node uses: ``values[name]`` where the node took one there (a robot
    folder's), else the one it computed, ``defaults[name]``; and its final descriptor
    (read-only where the spec is); ``values`` ({name: value}, as :func:`declare` returned
    it) is updated and returned. Call it before the parameter callbacks are added: the
    value is the node's own, not a request to check."""
    from rclpy.exceptions import ParameterUninitializedException
    from rclpy.parameter import Parameter

    for spec in specs:
        if not spec.computed:
            continue
        try:  # (a value the node took from elsewhere, a robot folder's, is set here too)
            unset = not node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            unset = True
        if unset:
            given = values[spec.name] or defaults[spec.name]
            value: list
            if spec.kind == "str[]":
                kind, value = Parameter.Type.STRING_ARRAY, [str(v) for v in given]
            else:
                kind, value = Parameter.Type.DOUBLE_ARRAY, [float(v) for v in given]
            result = node.set_parameters([Parameter(spec.name, kind, value)])[0]
            if not result.successful:
                raise ParameterConfigError(spec.name, result.reason)
            values[spec.name] = value
        if spec.read_only:  # the one difference from the descriptor declared
            node.set_descriptor(spec.name, spec.descriptor())
    return values


def usage_text(node: str, summary: str, specs) -> str:
    """A node's ``--help``: how to start it, what it is, and every parameter (name, type,
    default, what it accepts, whether it can be changed while running, meaning)."""
    import textwrap

    specs = list(specs)
    lines = [
        f"usage: ric {node.removeprefix('ric_')} [-h] [--ros-args [--params-file FILE] "
        "[-p NAME:=VALUE] ...]",
        f"   or: python -m {node} [-h] [--ros-args ...]",
        "",
        summary.strip(),
        "",
        f"Parameters, from a params file (section {node}: or /**: above ros__parameters:) "
        "or -p NAME:=VALUE; live: can be changed while running (ros2 param set).",
        "",
    ]
    rows = [("name", "type", "default", "accepts", "live")]
    rows += [
        (
            s.name,
            TYPE_NAMES[s.kind],
            s.default_text() if not s.computed else "computed",
            s.accepts_text(),
            "no" if s.read_only else "yes",
        )
        for s in specs
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    for i, row in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(row, widths)) + "  " + row[4])
        if i:
            lines += textwrap.wrap(
                specs[i - 1].descriptor().description,
                88,
                initial_indent="    ",
                subsequent_indent="    ",
            )
    return "\n".join(lines)


# The schema's type names (as generate_parameter_library writes them) -> a default of that
# type for ParamSpec, which takes its kind from the default.
_SCHEMA_TYPES = ("bool", "int", "double", "string", "double_array", "string_array")
# A placeholder of each type for a rule that finds no default (ParamSpec.required).
_PLACEHOLDERS: dict[str, Any] = {
    "bool": False,
    "int": 0,
    "double": 0.0,
    "string": "",
    "double_array": [],
    "string_array": [],
}
_ENTRY_KEYS = {
    "type",
    "default",
    "default_rule",
    "rule_args",
    "computed_at_start",
    "description",
    "read_only",
    "validation",
}
_VALIDATION_KEYS = {"choices", "size", "allow_empty", "bounds", "element_bounds"}
_BOUND_KEYS = {"lower", "upper", "lower_exclusive"}


class SchemaError(ValueError):
    """A parameter schema file that does not say what a parameter is; names the entry."""


def load_schema(path, m: int | None = None, rules: dict | None = None) -> tuple[ParamSpec, ...]:
    """The :class:`ParamSpec` of every entry of the parameter schema ``path`` (YAML), in
    the file's order.

    An entry, ``name: {...}``: ``type`` (bool, int, double, string, double_array,
    string_array), ``description``, optional ``read_only``; its default one of
    ``default`` (the value), ``computed_at_start`` (the node computes it at start; the
    text says what it is) or ``default_rule`` (a name of ``rules``, called as
    ``rules[name](param_name, m, **rule_args)``, returning the ParamSpec fields it
    decides: ``default`` or ``computed``); ``validation``: ``choices``, ``size`` (an
    array's length: a number, or ``per_joint``: ``m``), ``allow_empty`` ([] stands for
    the default), ``bounds`` (a scalar's) or ``element_bounds`` (each element's), each
    ``{lower, upper, lower_exclusive}``.

    ``m``: the controlled joints, for ``per_joint`` sizes and the rules (None: the file
    may have neither). Raises :class:`SchemaError` naming the entry at fault."""
    from pathlib import Path

    import yaml  # type: ignore[import-untyped]  # (no stubs in the venv)

    entries = yaml.safe_load(Path(path).read_text())
    if not isinstance(entries, dict):
        raise SchemaError(f"{path}: expected a map of parameter names to entries")
    return tuple(_spec_of(name, e, m, rules or {}, path) for name, e in entries.items())


def check_choices(specs, choices: dict, path) -> None:
    """Raise SchemaError unless every parameter of ``choices`` ({name: the values the code
    knows}) lists exactly those, in ``specs`` (a schema's choices are data, their meanings
    code: the two must not drift apart)."""
    for s in specs:
        if s.name in choices and tuple(s.choices) != tuple(choices[s.name]):
            raise SchemaError(
                f"{path}: parameter {s.name!r}: choices {list(s.choices)} are not the "
                f"code's {list(choices[s.name])}"
            )


def _spec_of(name: str, e, m: int | None, rules: dict, path) -> ParamSpec:
    def fail(why: str):
        return SchemaError(f"{path}: parameter {name!r}: {why}")

    if not isinstance(e, dict):
        raise fail("expected a map (type, default, description, ...)")
    unknown = set(e) - _ENTRY_KEYS
    if unknown:
        raise fail(f"unknown keys {sorted(unknown)}")
    kind = e.get("type")
    if kind not in _SCHEMA_TYPES:
        raise fail(f"type must be one of {list(_SCHEMA_TYPES)}, got {kind!r}")
    if not isinstance(e.get("description"), str) or not e["description"].strip():
        raise fail("needs a description")
    given = [k for k in ("default", "default_rule", "computed_at_start") if k in e]
    if len(given) != 1:
        raise fail(f"needs exactly one of default, default_rule, computed_at_start, got {given}")
    v = e.get("validation") or {}
    unknown = set(v) - _VALIDATION_KEYS
    if unknown:
        raise fail(f"unknown validation keys {sorted(unknown)}")
    array = kind.endswith("_array")
    bounds = v.get("element_bounds" if array else "bounds") or {}
    if v.get("bounds" if array else "element_bounds"):
        raise fail("an array has element_bounds, a scalar bounds")
    if set(bounds) - _BOUND_KEYS:
        raise fail(f"unknown bound keys {sorted(set(bounds) - _BOUND_KEYS)}")
    if bounds.get("lower_exclusive") and not array:
        # describe's floating_point_range / integer_range are inclusive: it could not say it
        raise fail("lower_exclusive is for element_bounds; a scalar's range is inclusive")
    size = v.get("size")
    if size == "per_joint":
        if m is None:
            raise fail("size per_joint needs the number of controlled joints")
        size = m
    elif size is not None and not (isinstance(size, int) and size > 0):
        raise fail(f"size must be a positive integer or per_joint, got {size!r}")
    fields: dict[str, Any] = {}
    if "default_rule" in e:
        rule = rules.get(e["default_rule"])
        if rule is None:
            raise fail(f"unknown default_rule {e['default_rule']!r} (known: {sorted(rules)})")
        fields = dict(rule(name, m, **(e.get("rule_args") or {})))
        fields.setdefault("default", _PLACEHOLDERS[kind])  # (required: a value is given)
    elif "computed_at_start" in e:
        fields = {"default": [], "computed": str(e["computed_at_start"])}
    else:
        fields = {"default": _typed(e["default"], kind, fail)}
    if fields.get("computed") and not array:
        raise fail("only an array's default can be computed at start")
    number = float if kind in ("double", "double_array") else int
    low, high = (
        None if bounds.get(k) is None else _typed(bounds[k], number.__name__, fail)
        for k in ("lower", "upper")
    )
    return ParamSpec(
        name,
        description=" ".join(e["description"].split()),
        low=low,
        high=high,
        low_exclusive=bool(bounds.get("lower_exclusive", False)),
        choices=tuple(v.get("choices") or ()),
        length=size,
        allow_empty=bool(v.get("allow_empty", False)),
        read_only=bool(e.get("read_only", False)),
        strings=kind == "string_array",
        **fields,
    )


def _typed(value, kind: str, fail):
    """``value`` as the schema's type ``kind`` says (a YAML ``1e-4`` reads as text:
    YAML 1.1 needs ``1.0e-4`` for a number)."""
    try:
        if kind == "bool" and isinstance(value, bool):
            return value
        if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
            return value
        if kind in ("double", "float") and not isinstance(value, bool):
            return float(value)
        if kind == "string" and isinstance(value, str):
            return value
        if kind == "double_array" and isinstance(value, list):
            return [float(x) for x in value]
        if kind == "string_array" and isinstance(value, list):
            return [str(x) for x in value]
    except (TypeError, ValueError):
        pass
    raise fail(f"{value!r} is not a {kind}")


# Per-joint parameters: one value per controlled joint, in the controlled joints' order. A
# params file may write each as a map by joint name ({joint: value}, as
# ``nullspace.weights.<joint>``), which :func:`joint_map_values` makes the array.
PER_JOINT_PARAMS = (
    "initial_joint_angles_deg",
    "M_j_des",
    "B_j_des",
    "K_j_des",
    "weight",
    "q_d_deg",
    "torque_limits",
    "effort_limits",
)


def joint_map_values(name: str, given: dict, joints) -> list:
    """The array (one value per joint of ``joints``, in that order) that the map by joint
    name ``given`` ({joint: value}) of the per-joint parameter ``name`` stands for.
    Raises :class:`ParameterConfigError` naming the parameter and the joints at fault when
    the map names a joint not in ``joints`` or misses one."""
    joints = [str(j) for j in joints]
    by_name = {str(k): v for k, v in given.items()}
    unknown = [j for j in by_name if j not in joints]
    missing = [j for j in joints if j not in by_name]
    if unknown or missing:
        why = (
            f"names {', '.join(unknown)}, no controlled joint of the arm"
            if unknown
            else f"has no value for {', '.join(missing)}"
        )
        raise ParameterConfigError(
            name, f"the map by joint name {why} (its controlled joints: {', '.join(joints)})"
        )
    return [by_name[j] for j in joints]


def resolve_joint_maps(node, arrays: dict) -> None:
    """Give the node, before it declares its parameters, the arrays ``arrays``
    ({parameter: (values, the names that carried its map by joint name)}:
    :func:`ric_msgs_py.robot.joint_maps_of`) in place of the maps: rclpy would ignore
    ``weight.joint1`` and the parameter would silently keep its default."""
    from rclpy.parameter import Parameter

    overrides = node._parameter_overrides  # rclpy's: every value the node was given
    for name, (values, keys) in arrays.items():
        for key in keys:
            del overrides[key]
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY, values)
