"""``python -m executive.campaign TASK --runs N ...``: see :func:`executive.campaign.runner.main`."""

import sys

from executive.campaign.runner import main

sys.exit(main())
