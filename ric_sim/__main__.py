"""``python -m ric_sim --ros-args ...``: the simulator node alone."""

import sys

from .node import main

sys.exit(main())
