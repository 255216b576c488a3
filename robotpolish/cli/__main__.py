"""``python -m robotpolish.cli``: the command line (as ``robotpolish`` and ``python -m robotpolish``)."""

import sys

from robotpolish.cli import main

sys.exit(main())
