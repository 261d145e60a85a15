"""``python3 -m solver``: the warpweft command line."""

import sys

from .cli import main

sys.exit(main())
