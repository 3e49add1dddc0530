"""``python -m olsf.cli``: the same as the ``olsf`` command."""

import sys

from olsf.cli.main import main

sys.exit(main())
