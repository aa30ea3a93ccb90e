"""The stability check of Section III-C: the convergence ratio of eqs 18-19 (Fig. 1).

The paper's iteration (eqs 16-17), on a one-degree-of-freedom loop::

    U_i  = U'_i + C E_i                  (16)  the control signal of epoch i
    U'_i = U'_{i-1} + K Q E_i            (17)  the torque primitive, updated online
    E_i / E_{i-1} = (1 + PC) / (1 + PC + PKQ)            (18)
    || (1 + PC) / (1 + PC + PKQ) ||_inf,Omega <= gamma < 1 (19)

How each block maps onto this project (the 1-DOF loop is one Cartesian axis of
the peg tip, ``stability.axis``, z by default: the insertion axis):

* **C**, the controller's PD: ``C(s) = K_p + K_d s`` on the position error
  [N/m], with ``K_p = controller.kp_pos`` and ``K_d`` the axis' diagonal entry
  of the critically damped task-space damping eq 11 uses at the start pose
  (:func:`cmpx.control.critical_damping`).
* **K**, the gains of eq 15: ``K(s) = alpha_t + beta_t s`` [N/m]. Eq 15 is
  ``epsilon = J^T (alpha_t e + beta_t e_dot)``: a Cartesian force ``K E``
  mapped to joint torques by ``J^T``. Every joint's regression (eqs 13-14) is
  the same linear operator Q (the covariances do not depend on epsilon), so
  ``tau_f = Q[J^T K E] = J^T Q[K E]`` for the Jacobian of the linearisation
  point, and the task-space force of that torque is ``Jbar^T J^T Q[K E] =
  Q[K E]`` (``Jbar^T J^T = I`` for the dynamically consistent inverse; a
  torque of the form ``J^T f`` has no null-space part). So in the Cartesian
  1-DOF loop the Jacobian cancels: ``K`` is ``alpha_t + beta_t s`` in N/m and
  ``Q`` is dimensionless (Nm -> Nm, identically N -> N), with no scaling.
* **Q**, the recursive regression (eqs 12-14) as a transfer function from
  the error epsilon it is driven with to the torque tau_f it outputs during
  the same movement (the "current regression update" of eq 17): either the
  paper's identified eq 20 (:data:`PAPER_Q`) or the same identification run on
  our regression (:func:`identify_regression`).
* **P**, the mechanism from the total control signal U to the tip position Y
  along the axis, identified from the simulated robot through the closed
  loop ``T = P/(1 + PC)`` (:func:`identify_plant`). The ratio of eq 18 is
  ``1/(1 + T K Q)``: it depends on P and C only through T, the measured
  quantity, so the split into P and C is for reporting; ``cmpx stability``
  also evaluates it with T's measured frequency response, no model assumed.

The band Omega (``stability.band_low`` .. ``band_high``, default 0.1-50 rad/s):
the lower edge is well below the slowest content of a 4 s movement (1.6 rad/s);
the upper edge sits above the highest frequency the 25 kernels of a 4 s TP can
represent (their spacing, 0.17 s, gives a Nyquist of ~19 rad/s) and above every
peak of the ratio seen here (5-25 rad/s); the 1 kHz sampling's Nyquist (3142
rad/s) is far above anything the models describe. Q is strictly proper, so the
ratio tends to 1 (0 dB) as omega grows, from above wherever P K Q lags by more
than 90 degrees (a force -> position mechanism, a double integrator, does): gamma
can therefore never be far below 1 on a wide band, and the criterion is decided
by the peak in the mid band, not by the band's edges. The command's CSV runs
to 500 rad/s so this is visible.

Modules
-------
* :mod:`~cmpx.stability.lti` -- transfer functions, C and K, closing the
  loop, eq 18, gamma of eq 19, the poles of the loop within an epoch;
* :mod:`~cmpx.stability.fit` -- output-error fitting, the fit [%], the
  measured frequency response, the test signals;
* :mod:`~cmpx.stability.identify` -- P on the simulated robot, Q from our
  regression, and the keys naming what each depends on (MuJoCo imported
  only there, when called);
* :mod:`~cmpx.stability.store` -- identified models cached on disk, in the
  user cache directory;
* :mod:`~cmpx.stability.criterion` -- gamma for a configuration's gains and
  law, and the learning commands' check from the cache only;
* :mod:`~cmpx.stability.design` -- the robust law's Q-filter cutoff designed
  from the identified P and Q.

The robust law (``learner=robust``) filters the learned TP between epochs with
a zero-phase low-pass F (:mod:`cmpx.qfilter`); its ratio is F times eq 18's
(:func:`~cmpx.stability.lti.configured_ratio`), and gamma of the configured
law is the peak of that over the band.
"""

from cmpx.stability.criterion import (
    NOT_CACHED,
    Check,
    cached_check,
    cached_plant,
    cached_regression,
    channel_gains,
    check,
    filter_gain,
    law_name,
    log_cached_check,
    plant_for,
    regression_for,
    stability_margin,
    store_plant,
    store_regression,
)
from cmpx.stability.design import DESIGN_TARGET, CutoffDesign, design_cutoff
from cmpx.stability.fit import (
    Fit,
    band_limited_noise,
    fit_percent,
    fit_transfer_function,
    frequency_response_estimate,
    svf_estimate,
)
from cmpx.stability.identify import (
    AXES,
    SIGNAL_SEED,
    PlantIdentification,
    RegressionSettings,
    identify_plant,
    identify_regression,
    is_rotational,
    plant_fingerprint,
    regression_key,
    regression_response,
)
from cmpx.stability.lti import (
    PAPER_Q,
    Margin,
    TransferFunction,
    band_grid,
    closed_loop,
    configured_ratio,
    convergence_ratio,
    epoch_loop_poles,
    epoch_loop_stable,
    gamma,
    learning_gain,
    pd_controller,
    plant_from_closed_loop,
    ratio_from_closed_loop,
    zoh_discretize,
)

__all__ = [
    "AXES",
    "DESIGN_TARGET",
    "NOT_CACHED",
    "PAPER_Q",
    "SIGNAL_SEED",
    "Check",
    "CutoffDesign",
    "Fit",
    "Margin",
    "PlantIdentification",
    "RegressionSettings",
    "TransferFunction",
    "band_grid",
    "band_limited_noise",
    "cached_check",
    "cached_plant",
    "cached_regression",
    "channel_gains",
    "check",
    "closed_loop",
    "configured_ratio",
    "convergence_ratio",
    "epoch_loop_poles",
    "design_cutoff",
    "epoch_loop_stable",
    "filter_gain",
    "fit_percent",
    "fit_transfer_function",
    "frequency_response_estimate",
    "gamma",
    "identify_plant",
    "identify_regression",
    "is_rotational",
    "law_name",
    "learning_gain",
    "log_cached_check",
    "pd_controller",
    "plant_fingerprint",
    "plant_for",
    "plant_from_closed_loop",
    "ratio_from_closed_loop",
    "regression_for",
    "regression_key",
    "regression_response",
    "stability_margin",
    "store_plant",
    "store_regression",
    "svf_estimate",
    "zoh_discretize",
]
