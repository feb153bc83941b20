"""Studies beyond the paper, each a sweep into its own store and a REPORT section.

One protocol and one runner (:mod:`~.protocol`), a registry the command line reads
(:mod:`~.registry`): the perception-error study (``perception``), the surface-transition
study (``transitions``) and the friction-estimate study (``friction``); each study's
scenarios, plan and measures are in ``NAME.py``, its tables, figures and section in
``NAME_study.py``.
"""
