import sys

from pdpso.cli.main import main

sys.exit(main())
