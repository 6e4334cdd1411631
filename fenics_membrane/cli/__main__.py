"""``python -m fenics_membrane.cli``: the ``fenics-membrane`` command."""

import sys

from . import main

sys.exit(main())
