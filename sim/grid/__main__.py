"""`python -m sim.grid`: see sim/grid/cli.py."""

import sys

from sim.grid.cli import main

sys.exit(main())
