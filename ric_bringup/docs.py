"""Documentation generated from the code, so the README cannot drift from it."""

from __future__ import annotations


def _default(spec) -> str:
    if spec.kind == "float[]":
        return "unset" if not spec.default else "[" + ", ".join(f"{v:g}" for v in spec.default) + "]"
    if isinstance(spec.default, str):
        return f"`{spec.default}`" if spec.default else '""'
    return f"{spec.default:g}" if isinstance(spec.default, float) else str(spec.default)


def _range(spec) -> str:
    if spec.choices:
        return " \\| ".join(spec.choices)
    if spec.low is None and spec.high is None:
        return ""
    lo = "" if spec.low is None else f"{spec.low:g}"
    hi = "" if spec.high is None else f"{spec.high:g}"
    return f"[{lo}, {hi}]" if spec.kind != "float[]" else f"each ≥ {lo}"


def parameter_table() -> str:
    """Markdown table of every parameter of both nodes (section, name, default, range,
    runtime-changeable, description)."""
    from ric_controller.node import controller_params
    from ric_sim.node import SHARED_PARAMS, SIM_PARAMS

    rows = ["| node | parameter | default | accepts | live | meaning |",
            "|---|---|---|---|---|---|"]
    shared = {s.name for s in SHARED_PARAMS}
    for node, specs in (("both (`/**`)", SHARED_PARAMS),
                        ("ric_sim", [s for s in SIM_PARAMS if s.name not in shared]),
                        ("ric_controller", controller_params(4))):
        for s in specs:
            desc = s.descriptor().description.replace("|", "\\|")
            rows.append(f"| {node} | `{s.name}` | {_default(s)} | {_range(s)} | "
                        f"{'no' if s.read_only else 'yes'} | {desc} |")
    return "\n".join(rows)
