"""``python -m marl_attn.cli``: the ``marl-attn`` command."""

import sys

from marl_attn.cli.main import main

sys.exit(main())
