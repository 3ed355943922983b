"""``python -m ric_bringup.cli``: the ``ric`` command."""

import sys

from . import main

sys.exit(main())
