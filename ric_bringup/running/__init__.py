"""Running: a run's processes or its in-process lockstep (``orchestrator``, ``inproc``), the
private ROS environment they run in (``rosenv``, ``shm``, ``lowlatency``), the scenarios they
run (``scenarios``) and several runs at a time (``jobs``)."""
