"""``python -m torcreep``: the same as the ``torcreep`` command."""

import sys

from torcreep.cli import main

sys.exit(main())
