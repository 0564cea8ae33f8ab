"""`python -m tsnav.services.dashboard`: run the dashboard (see `tsnav dashboard --help`)."""

import sys

from tsnav.kernel.serve import main

sys.exit(main("dashboard"))
