"""`python -m armesh.cli ...` is the `armesh` command."""

import sys

from armesh.cli.main import main

sys.exit(main())
