"""`python -m tsnav.services.sim`: run the sim service (see `tsnav serve sim --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("sim"))
