"""``python -m simulators.simrig [--config FILE] [--ports-file FILE] [--realtime]``."""

import sys

from simulators.simrig.serve import main

sys.exit(main())
