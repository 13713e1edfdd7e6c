"""``python -m sotseq.cli``: the same as the installed ``sotseq`` command."""

import sys

from sotseq.cli import main

sys.exit(main())
