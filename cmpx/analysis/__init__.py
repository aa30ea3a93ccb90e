"""What the experiment scripts share, so that each ``experiments/*.py`` is thin.

Every epoch count here follows :func:`cmpx.convergence.epochs_to_threshold`,
the rule the learner itself stops by.

:mod:`~cmpx.analysis.compose`
    a validated config from Hydra overrides, as ``cmpx <command>`` composes it;
:mod:`~cmpx.analysis.curves`
    learning past e_c (``learner.stop_at_e_c=false``) and one row per
    (hole, epoch) of what each execution did;
:mod:`~cmpx.analysis.long_run`, :mod:`~cmpx.analysis.deviations`,
:mod:`~cmpx.analysis.calibration`, :mod:`~cmpx.analysis.grid`
    the metrics of the long-run, deviation, e_c calibration and learning-gain
    grid experiments;
:mod:`~cmpx.analysis.summaries`
    reading and checking runs' ``summary.csv`` tables, and the epochs table of
    Fig. 5.
"""
