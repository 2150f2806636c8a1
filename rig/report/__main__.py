"""``python -m rig.report RUN... [--out DIR]``, the same as ``rig report``."""

import sys

from rig.report.cmd import main

sys.exit(main())
