import sys

from robotpolish.cli import main

sys.exit(main())
