"""``python -m neuroplanner.cli``: the same as ``python -m neuroplanner``."""

import sys

from neuroplanner.cli import main

sys.exit(main())
