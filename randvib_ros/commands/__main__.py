"""`python -m randvib_ros.commands`: the `randvib` command."""

import sys

from randvib_ros.commands.main import main

sys.exit(main())
