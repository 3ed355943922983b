"""``python -m ric_controller --ros-args ...``: the controller node alone."""

import sys

from .node import main

sys.exit(main())
