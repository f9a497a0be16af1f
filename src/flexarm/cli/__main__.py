"""``python -m flexarm.cli …``: the ``flexarm`` command (:func:`flexarm.cli.main`)."""

import sys

from . import main

sys.exit(main())
