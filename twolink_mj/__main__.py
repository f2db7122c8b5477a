"""``python -m twolink_mj``: the same as the ``twolink`` command."""

from twolink_mj.cli.main import main

raise SystemExit(main())
