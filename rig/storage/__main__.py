"""``python -m rig.storage``: the run file's layout as docs/run-file.md shows it (see
`rig.storage.schema.main`)."""

from rig.storage.schema import main

raise SystemExit(main())
