"""`ric bench`: benchmark figures, never timed tests.

The laboratory beside the product: what a control step costs (``law``), how fast the
lockstep loop runs over ROS 2 and against what ceiling (``loop``, ``pingpong``), the realtime
loop set against the machine's own stalls (``realtime``, ``stallprobe``), the world and the
recorder alone. Every function prints or returns figures; none asserts a speed.
"""

from .figures import bench_figures, print_figures
from .law import _cases, bench_law, plot_law, print_table, time_law
from .loop import (
    _light_run,
    bench_loop,
    bench_pingpong,
    bench_recording,
    bench_scenario_loop,
    bench_world,
    print_scenario_loop,
)
from .realtime import (
    away_from_stalls,
    bench_realtime,
    bench_wakeup,
    machine_stopped_ms,
    plot_realtime,
)
from .results import machine, write_results
from .study import bench_study

__all__ = [
    "bench_figures",
    "print_figures",
    "bench_law",
    "plot_law",
    "print_table",
    "time_law",
    "bench_loop",
    "bench_pingpong",
    "bench_recording",
    "bench_world",
    "bench_scenario_loop",
    "print_scenario_loop",
    "bench_realtime",
    "bench_wakeup",
    "machine_stopped_ms",
    "away_from_stalls",
    "plot_realtime",
    "machine",
    "write_results",
    "bench_study",
    "_cases",
    "_light_run",
]
