"""The robustness study of the paper (section V): plan, replay on perturbed terrain, tabulate.

* :mod:`.core`: :class:`StudyConfig`, :func:`run_study`, the table (:data:`TABLE_COLUMNS`,
  :func:`format_table`, :func:`write_table`) and the tasks run by the worker processes;
* :mod:`.figures`: the study's PNG figures, after the paper's;
* :mod:`.commands`: ``erm-plan study``.

It uses :mod:`erm_planner.simulation` (replays) and :mod:`erm_planner.planner`; neither
imports it back.
"""

from .core import (TABLE_COLUMNS, StudyConfig, StudyResult, format_table, plan_task,
                   replay_task, run_study, study_command, write_table)

__all__ = ["TABLE_COLUMNS", "StudyConfig", "StudyResult", "format_table", "plan_task",
           "replay_task", "run_study", "study_command", "write_table"]
