"""``python -m echinus.cli``: the same as the ``echinus`` command."""

import sys

from echinus.cli import main

sys.exit(main())
