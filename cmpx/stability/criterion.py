"""gamma of eq 19 for a configuration's gains, and the learning commands' use of it.

Two ways to obtain P and Q:

* :func:`plant_for`, :func:`regression_for`, :func:`check`: from the cache
  (:mod:`cmpx.stability.store`), else identified now (seconds) and cached.
  For ``cmpx stability`` and the experiments.
* :func:`cached_check`, :func:`log_cached_check`: from the cache only. A
  learning command (``cmpx learn``, ``loo``, ``expand``) never pays for an
  identification: on a miss it logs one line naming ``cmpx stability``,
  which computes and caches P and Q, and goes on.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cmpx.qfilter import magnitude
from cmpx.stability.fit import Fit
from cmpx.stability.identify import (
    SIGNAL_SEED,
    PlantIdentification,
    RegressionSettings,
    identify_plant,
    identify_regression,
    is_rotational,
    plant_fingerprint,
    regression_key,
)
from cmpx.stability.lti import (
    Margin,
    TransferFunction,
    gamma,
    learning_gain,
    plant_from_closed_loop,
)
from cmpx.stability.store import load_plant, load_regression, save_plant, save_regression

if TYPE_CHECKING:
    from cmpx.config import CmpxConf

# What this process identified, in case the cache could not be written.
_PLANTS: dict[str, tuple[TransferFunction, TransferFunction]] = {}
_REGRESSIONS: dict[str, TransferFunction] = {}


def cached_plant(conf: CmpxConf) -> tuple[TransferFunction, TransferFunction] | None:
    """(P, C) of the configuration from the cache, or None: never identifies.

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    (P, C) : (TransferFunction, TransferFunction) or None
        The mechanism [m/N] and the controller's PD [N/m] on
        ``stability.axis``.
    """
    key = plant_fingerprint(conf)
    if key in _PLANTS:
        return _PLANTS[key]
    found = load_plant(key)
    if found is None:
        return None
    T, C = found
    return plant_from_closed_loop(T, C), C


def plant_for(conf: CmpxConf) -> tuple[TransferFunction, TransferFunction, str]:
    """(P, C, source) of the configuration, identified now on a cache miss.

    Parameters
    ----------
    conf : CmpxConf

    Returns
    -------
    P, C : TransferFunction
        The mechanism [m/N] and the controller's PD [N/m].
    source : {"cache", "identified"}
        "identified": :func:`cmpx.stability.identify.identify_plant` ran
        (a few seconds) and its result was cached.
    """
    found = cached_plant(conf)
    if found is not None:
        return (*found, "cache")
    ident = identify_plant(conf)
    store_plant(ident)
    _PLANTS[ident.fingerprint] = (ident.plant, ident.controller)
    return ident.plant, ident.controller, "identified"


def store_plant(ident: PlantIdentification) -> Path | None:
    """Cache an identified plant (T and C, keyed on its fingerprint).

    Returns
    -------
    pathlib.Path or None
        The file written, or None when it could not be (a warning says why).
    """
    return save_plant(ident.fingerprint, ident.closed_loop, ident.controller,
                      axis=ident.axis, plant=ident.plant.to_dict(),
                      task_inertia=ident.task_inertia)


def cached_regression(settings: RegressionSettings, bandwidth: float = 50.0,
                      seed: int = SIGNAL_SEED) -> TransferFunction | None:
    """Q for these settings from the cache, or None: never identifies.

    Parameters
    ----------
    settings : RegressionSettings
    bandwidth : float
        Of the identification's error signal [rad/s].
    seed : int
        Of the signal.
    """
    key = regression_key(settings, bandwidth, seed)
    return _REGRESSIONS.get(key) or load_regression(key)


def regression_for(settings: RegressionSettings, bandwidth: float = 50.0,
                   seed: int = SIGNAL_SEED) -> tuple[TransferFunction, str]:
    """(Q, source) for these settings, identified now on a cache miss.

    Parameters
    ----------
    settings : RegressionSettings
    bandwidth : float
        Of the identification's error signal [rad/s].
    seed : int
        Of the signal.

    Returns
    -------
    Q : TransferFunction
    source : {"cache", "identified"}
        "identified": :func:`cmpx.stability.identify.identify_regression`
        ran (about a second) and its result was cached.
    """
    found = cached_regression(settings, bandwidth, seed)
    if found is not None:
        return found, "cache"
    fit = identify_regression(settings, bandwidth, seed=seed)
    store_regression(settings, bandwidth, seed, fit)
    return fit.tf, "identified"


def store_regression(settings: RegressionSettings, bandwidth: float, seed: int,
                     fit: Fit) -> Path | None:
    """Cache an identified Q (:func:`cmpx.stability.identify.identify_regression`).

    Returns
    -------
    pathlib.Path or None
        The file written, or None when it could not be (a warning says why).
    """
    key = regression_key(settings, bandwidth, seed)
    _REGRESSIONS[key] = fit.tf
    return save_regression(key, settings, bandwidth, seed, fit)


@dataclass(frozen=True)
class Check:
    """The stability check of a configuration's gains.

    Attributes
    ----------
    margin : Margin
        gamma of eq 19 and where it is reached.
    alpha_t, beta_t : float
        The gains of the checked channel: eq 15's [N/m, N s/m], or for a
        rotation axis alpha_r, beta_r [Nm/rad, Nm s/rad] (``names``).
    band : (float, float)
        The band Omega [rad/s].
    source : str
        Where P and Q came from: "cache", "identified", or both named.
    law : str
        The learning law checked when it is not the paper's (:func:`law_name`;
        empty for the paper's): the robust law's Q-filtered form.
    names : (str, str)
        The names of the two gains (:func:`channel_gains`).
    axis : str
        ``stability.axis``.
    """

    margin: Margin
    alpha_t: float
    beta_t: float
    band: tuple[float, float]
    source: str
    law: str = ""
    names: tuple[str, str] = ("alpha_t", "beta_t")
    axis: str = "z"

    def _law(self) -> str:
        axis = f", rotation {self.axis}" if is_rotational(self.axis) else ""
        return axis + (f", {self.law}" if self.law else "")

    def _gains(self) -> str:
        return (f"{self.names[0]} = {self.alpha_t:g}, {self.names[1]} = {self.beta_t:g}")

    def warning(self, threshold: float = 1.0) -> str | None:
        """A one-line warning when the criterion is not met, else None.

        Parameters
        ----------
        threshold : float
            gamma at or above which to warn (1: eq 19 as the paper states
            it). An unstable loop within an epoch always warns.
        """
        if self.margin.gamma < threshold and self.margin.epoch_loop_stable:
            return None
        loop = "" if self.margin.epoch_loop_stable else "; the loop within an epoch is unstable"
        return (f"stability (eq 19{self._law()}): gamma = {self.margin.gamma:.3f} >= "
                f"{threshold:g} at {self.margin.omega_peak:.1f} rad/s for "
                f"{self._gains()} (band {self.band[0]:g}-"
                f"{self.band[1]:g} rad/s{loop}): the error is not guaranteed to decrease "
                "epoch to epoch")

    def summary(self) -> str:
        """One line: gamma, where, for which gains, and that the criterion is met."""
        return (f"stability (eq 19{self._law()}): gamma = {self.margin.gamma:.3f} < 1 at "
                f"{self.margin.omega_peak:.1f} rad/s for {self._gains()} "
                f"(band {self.band[0]:g}-{self.band[1]:g} rad/s): "
                "the criterion is met")


def channel_gains(conf: CmpxConf) -> tuple[float, float, tuple[str, str]]:
    """The gains of the feedback error on ``stability.axis``, and their names.

    Returns
    -------
    alpha, beta : float
        ``learner.alpha_t``, ``beta_t`` [N/m, N s/m] for a position axis (eq
        15), ``learner.alpha_r``, ``beta_r`` [Nm/rad, Nm s/rad] for a rotation
        axis (the orientation channel); ``K = alpha + beta s``.
    names : (str, str)
        Their names, for the lines that print them.
    """
    lc = conf.learner
    if is_rotational(conf.stability.axis):
        return lc.alpha_r, lc.beta_r, ("alpha_r", "beta_r")
    return lc.alpha_t, lc.beta_t, ("alpha_t", "beta_t")


def filter_gain(conf: CmpxConf) -> Callable[[np.ndarray], np.ndarray] | None:
    """The configured law's between-epoch filter gain ``omega -> F`` [rad/s -> 1].

    None for the paper's law (``learner.q_filter_cutoff`` null); for the
    robust law the zero-phase Butterworth's :func:`cmpx.qfilter.magnitude`.
    """
    lc = conf.learner
    if lc.q_filter_cutoff is None:
        return None
    cutoff, order, dt = lc.q_filter_cutoff, lc.q_filter_order, conf.robot.timestep
    return functools.partial(magnitude, cutoff=cutoff, order=order, dt=dt)


def law_name(conf: CmpxConf) -> str:
    """The configured learning law in words, for the check's lines ("" for the paper's)."""
    lc = conf.learner
    if lc.q_filter_cutoff is None:
        return ""
    return (f"Q-filtered, cutoff {lc.q_filter_cutoff:g} rad/s, order {lc.q_filter_order} "
            "forwards and backwards")


def _check(conf: CmpxConf, P: TransferFunction, C: TransferFunction, Q: TransferFunction,
           source: str) -> Check:
    st = conf.stability
    alpha, beta, names = channel_gains(conf)
    K = learning_gain(alpha, beta)
    band = (st.band_low, st.band_high)
    return Check(gamma(P, C, K, Q, band, filter_gain=filter_gain(conf)),
                 alpha, beta, band, source, law_name(conf), names, st.axis)


def check(conf: CmpxConf) -> Check:
    """gamma of eq 19 for the configuration's gains and law, identifying on a cache miss.

    For the robust law gamma is that of the Q-filtered ratio
    (:func:`cmpx.stability.lti.configured_ratio`). Q is identified from our
    regression at the configuration's learner settings (covariance cap
    included), P by :func:`plant_for`.

    Parameters
    ----------
    conf : CmpxConf
        ``learner.alpha_t``, ``learner.beta_t`` and the ``stability`` band.

    Returns
    -------
    Check
    """
    P, C, p_source = plant_for(conf)
    Q, q_source = regression_for(RegressionSettings.from_conf(conf),
                                 conf.stability.bandwidth)
    source = p_source if p_source == q_source else f"P {p_source}, Q {q_source}"
    return _check(conf, P, C, Q, source)


def cached_check(conf: CmpxConf) -> Check | None:
    """:func:`check` from the cache only: None when P or Q is not cached.

    Costs a compilation of the scene (for its fingerprint) and the
    evaluation of eq 19, well under a second.
    """
    plant = cached_plant(conf)
    if plant is None:
        return None
    Q = cached_regression(RegressionSettings.from_conf(conf), conf.stability.bandwidth)
    if Q is None:
        return None
    return _check(conf, *plant, Q, "cache")


#: What a learning command logs when the cache has no P or Q for its configuration.
NOT_CACHED = ("stability (eq 19): not checked, the cache has no identification for this "
              "configuration; `cmpx stability` with the same overrides computes it")


def log_cached_check(conf: CmpxConf, log: logging.Logger) -> Check | None:
    """The learning commands' check: one line on ``log``, never an identification.

    A warning (:meth:`Check.warning`) when the criterion is not met, else
    an INFO line with gamma; on a cache miss the INFO line
    :data:`NOT_CACHED`.

    Parameters
    ----------
    conf : CmpxConf
    log : logging.Logger

    Returns
    -------
    Check or None
        None on a cache miss.
    """
    found = cached_check(conf)
    if found is None:
        log.info(NOT_CACHED)
    elif found.warning() is not None:
        log.warning(found.warning())
    else:
        log.info(found.summary())
    return found


def stability_margin(conf: CmpxConf) -> float:
    """gamma of eq 19 for the configuration's gains (:func:`check`).

    Returns
    -------
    float
        >= 1: the criterion is not met.
    """
    return check(conf).margin.gamma
