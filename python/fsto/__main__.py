import sys

from fsto.cli import main

sys.exit(main())
