"""``python -m rig.report RUN... [--out DIR]``, the same as ``rig report``."""

import sys

from rig.cli.report import main

sys.exit(main())
