"""``python -m idapbc``: the command-line interface."""

import sys

from idapbc.cli import main

if __name__ == "__main__":
    sys.exit(main())
