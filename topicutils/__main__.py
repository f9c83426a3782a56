"""``python -m topicutils``: see :mod:`topicutils.cli`."""

import sys

from topicutils.cli import main

sys.exit(main())
