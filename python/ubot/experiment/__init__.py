"""The paper's experiment (Sec. V) as data: schedules, rollouts, Table-I metrics, the report.

* ``schedules``: command schedules (idle, learning sweep, reference runs), their rollout
  on an env into run logs, and ``ExperimentSettings`` (shared by ``ubot demo`` and
  ``ubot run experiment``).
* ``metrics``: the Table-I metrics of trials and of run logs.
* ``report``: figures and ``report.html`` (matplotlib, headless).
"""
