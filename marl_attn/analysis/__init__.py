"""What a run measured, for people to read: the report (Fig. 4, Fig. 5, the attention table,
``report.md``, ``summary.json``), pictures of the world, the GIF of the ACL driving, and the
sweep's report across seeds.

- :mod:`~marl_attn.analysis.report`: :func:`write_report` of one run;
- :mod:`~marl_attn.analysis.sweep_report`: medians and bands over seeds of a sweep;
- :mod:`~marl_attn.analysis.pictures`: :func:`snapshot` of the road, camera and IR;
- :mod:`~marl_attn.analysis.movie`: :func:`drive_gif`;
- :mod:`~marl_attn.analysis.tables`: the attention analysis' count tables.
"""

from marl_attn.analysis.movie import drive_gif
from marl_attn.analysis.report import write_report
from marl_attn.analysis.sweep_report import write_sweep_report

__all__ = ["drive_gif", "write_report", "write_sweep_report"]
