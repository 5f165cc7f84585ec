"""``python -m marl_attn.scenario [--schema PATH] [FILE ...]``: validate scenario files, or
write the JSON Schema of the scenario files."""

import sys

from marl_attn.scenario.io import main

sys.exit(main())
