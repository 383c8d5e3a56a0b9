"""``python -m resilient_dsc`` is the ``resilient-dsc`` command."""

import sys

from .cli import main

sys.exit(main())
