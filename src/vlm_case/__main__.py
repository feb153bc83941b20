"""``python -m vlm_case`` runs the command line."""

import sys

from vlm_case.cli.main import main

sys.exit(main())
