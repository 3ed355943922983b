"""Analysis: a run's metrics and verdicts from its recording (``metrics``, ``stability``,
``scenario_metrics``, ``kinematics``, ``control_verdict``), its stability margin
(``margin``, with ``command_lag``) and its figures (``plots``, ``animation``, ``figures``)."""
