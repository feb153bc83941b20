"""What stored results show: built from what is on disk, never from a simulation.

:mod:`~vlm_case.analysis.aggregate` (the paper's metrics over a set of runs),
:mod:`~vlm_case.analysis.tables` (Tables 2-5 beside the published values),
:mod:`~vlm_case.analysis.perception_table` (Table 1), :mod:`~vlm_case.analysis.figures`
(Figures 5-8), :mod:`~vlm_case.analysis.report` (REPORT.md) and
:mod:`~vlm_case.analysis.reproduce` (all of it from one sweep: ``vlm-case reproduce``);
:mod:`~vlm_case.analysis.plot` draws one stored run; :mod:`~vlm_case.analysis.plotting` is
the one matplotlib set-up every figure uses, :mod:`~vlm_case.analysis.sections` the markdown
and CSV writing the report and the studies share.
"""
