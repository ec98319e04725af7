"""``python -m neuroplanner <verb>``: the command line, without the installed script."""

import sys

from neuroplanner.cli import main

sys.exit(main())
