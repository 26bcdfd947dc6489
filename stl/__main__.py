"""``python -m stl``: the same as the ``stl`` command."""

import sys

from stl.cli import main

sys.exit(main())
