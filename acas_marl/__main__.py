"""``python -m acas_marl``: the same as the ``acas-marl`` command."""

import sys

from acas_marl.cli import main

sys.exit(main())
