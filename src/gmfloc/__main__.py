"""``python -m gmfloc``: the ``gmfloc`` command line."""

import sys

from gmfloc.cli.main import main

sys.exit(main())
