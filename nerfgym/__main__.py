import sys

from nerfgym.cli import main

sys.exit(main())
