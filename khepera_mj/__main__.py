"""``python -m khepera_mj``: the ``khepera-mj`` command line."""

import sys

from khepera_mj.cli import main

sys.exit(main())
