"""``python -m ric_state_publisher --ros-args ...``: the state publisher node alone."""

import sys

from .node import main

sys.exit(main())
