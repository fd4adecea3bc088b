import sys

from irdepth.cli import main

sys.exit(main())
