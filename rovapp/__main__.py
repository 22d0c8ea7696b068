"""``python -m rovapp`` runs the CLI."""

import sys

from rovapp.cli import main

sys.exit(main())
