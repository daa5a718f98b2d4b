"""``python -m torcreep.cli``: the same as the ``torcreep`` command."""

import sys

from torcreep.cli import main

sys.exit(main())
