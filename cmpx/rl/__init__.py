"""Reinforcement learning of torque primitives by rollouts alone (``cmpx rl``).

The paper's Section V contrasts its iterative learning with explorative
methods that optimise a policy's parameters from the cost of whole
executions. This package runs two such methods on the same TP (eq 12), task,
controller and cost e_p (eq 21) as the learner:

* :mod:`cmpx.rl.cmaes`: CMA-ES through pycma, the reference implementation;
* :mod:`cmpx.rl.pibb`: PI^BB (Stulp & Sigaud 2012), reward-weighted averaging
  with covariance adaptation, in numpy;
* :mod:`cmpx.rl.methods`: each built from the ``rl`` section, the entries
  ``rl.method`` names (:data:`cmpx.registry.RL_METHODS`);
* :mod:`cmpx.rl.rollouts`: a population of fixed TPs executed as one batch;
* :mod:`cmpx.rl.search`: the generations, the budget, the count of
  rollouts to e_c and the replay of an interrupted run's generations.
"""

from cmpx.rl.cmaes import CmaEs
from cmpx.rl.pibb import PiBB, cost_weights
from cmpx.rl.rollouts import Rollouts, run_rollouts
from cmpx.rl.search import Generation, ReplayError, SearchResult, search

__all__ = ["CmaEs", "Generation", "PiBB", "ReplayError", "Rollouts", "SearchResult",
           "cost_weights", "run_rollouts", "search"]
