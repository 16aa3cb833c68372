"""``python -m zonojax.cli``: the ``zonojax`` command."""

import sys

from zonojax.cli import main

sys.exit(main())
