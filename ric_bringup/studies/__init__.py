"""Studies: many runs and what they show together (``study``, ``sweep``, ``compare``,
``tune``), and a scenario written for an arm from its URDF (``scenario_new``)."""
