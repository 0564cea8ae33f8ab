"""`python -m tsnav.services.planner`: run the planner service (see `tsnav serve planner --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("planner"))
