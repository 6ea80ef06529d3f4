"""``python -m hil``: the HIL harness's command line (hil.run.cli)."""

import sys

from hil.run.cli import main

sys.exit(main())
