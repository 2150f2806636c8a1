"""``python -m rig.daemon``: the daemon in the foreground (same as ``rig daemon``)."""

import sys

from rig.daemon.service import main

if __name__ == "__main__":
    sys.exit(main())
