"""``python -m roughcharge.service.cli``: the ``roughcharge`` command."""

import sys

from roughcharge.service.cli import main

sys.exit(main())
