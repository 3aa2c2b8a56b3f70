"""`python -m d2rl.sweep ...`: the same as `d2rl-sweep reproduce ...`."""

import sys

from d2rl.sweep.command import main

sys.exit(main())
