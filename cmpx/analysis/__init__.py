"""The experiments' computations, tables and figures, which the scripts in ``experiments/`` call.

A script parses its arguments, runs ``cmpx`` or calls in here, and writes
the files; everything it computes is here, and so is what the tests test.
Every epoch count follows :func:`cmpx.convergence.epochs_to_threshold`, the
rule the learner itself stops by.

:mod:`~cmpx.analysis.compose`
    a validated config from Hydra overrides, as ``cmpx <command>`` composes it;
:mod:`~cmpx.analysis.curves`
    learning past e_c (``learner.stop_at_e_c=false``) and one row per
    (hole, epoch) of what each execution did;
:mod:`~cmpx.analysis.summaries`
    reading and checking runs' ``summary.csv`` tables, and the epochs table of
    Fig. 5 (:mod:`cmpx.commands.side_by_side` runs ``cmpx`` commands side by side);
:mod:`~cmpx.analysis.long_run`, :mod:`~cmpx.analysis.deviations`,
:mod:`~cmpx.analysis.calibration`
    the long run past convergence, the deviations from the paper's
    parameters, the calibration of e_c;
:mod:`~cmpx.analysis.grid` (and ``grid_inputs``, ``grid_readme``, ``grid_readme_models``,
``grid_text``)
    does gamma < 1 predict the gains that keep converging? (``results/stability/``);
:mod:`~cmpx.analysis.generalization` (and ``generalization_runs``,
``generalization_tables``, ``generalization_sweep``)
    generalization over the tool mass and the duration (``results/generalization/``);
:mod:`~cmpx.analysis.robust` (and ``robust_runs``, ``robust_readme``)
    the robust law beside the paper's (``results/robust/``);
:mod:`~cmpx.analysis.rl_vs_ilc` (and ``rl_vs_ilc_readme``)
    ILC against reinforcement learning (``results/rl/``);
``figures_*``, :mod:`~cmpx.analysis.scene_pictures`
    the figures, each module those of one experiment.
"""
