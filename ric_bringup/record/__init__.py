"""Recording: what a run keeps of its topics (``monitor``, ``recorders``, ``bag`` and
``recording`` on ``mcapfile``), the recording read back as arrays cut at resets and
parameter changes (``recording_series``), and the arm's frames live and recorded
(``transforms``, ``live_tf``, ``foxglove_view``). Imports nothing of the zones above it."""
