"""Statistical generalization F: c -> [w_q, w_tau] from the database H (eq 23).

Three regressors with one scikit-learn-style interface:

* ``fit(C, W)``: C (L, Dc) query points ``c_k`` of eq 22 (task parameters,
  metres), W (L, K) the flattened weights of the L examples;
* ``predict(C_new, return_std=False)``: C_new (Q, Dc) -> (Q, K) predicted
  weights, and with ``return_std`` also a (Q, K) standard deviation in the
  units of W.

``GPRGeneralizer`` is the paper's choice (Gaussian process regression as in its
ref [7]); ``LWRGeneralizer`` is the locally weighted regression of ref [1] (Ude,
Gams, Asfour, Morimoto 2010); ``MeanGeneralizer`` is a baseline: the TPs of
different holes share a large common part (tool weight, friction), so an estimate
that ignores c entirely already helps, and the GP's own contribution is what it
gains over this baseline.

Degenerate databases, for all three:

* L = 0: ``predict`` returns zeros, the paper's initial TP when the database is
  empty (Section V, protocol (a)); the std is zeros too and carries no information.
* L = 1: ``predict`` returns that single example for every query; the std is
  zeros (one example says nothing about spread).  No hyper-parameters are fitted.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.optimize
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as C_

from cmpx.registry import GENERALIZERS

__all__ = [
    "GENERALIZERS",
    "Estimate",
    "GPRGeneralizer",
    "Generalizer",
    "LWRGeneralizer",
    "MeanGeneralizer",
    "estimate_initial",
    "make_generalizer",
]


def _check_fit(C, W) -> tuple[np.ndarray, np.ndarray]:
    C = np.asarray(C, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    if C.ndim != 2 or W.ndim != 2:
        raise ValueError(f"fit expects C (L, Dc) and W (L, K), got shapes {C.shape} and {W.shape}")
    if C.shape[0] != W.shape[0]:
        raise ValueError(f"C has {C.shape[0]} rows but W has {W.shape[0]}")
    if C.shape[0] > 0 and C.shape[1] == 0:
        raise ValueError("queries have dimension 0")
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(W))):
        raise ValueError("C and W must be finite")
    return C, W


class Generalizer(BaseEstimator):
    """Base of the generalizers F of eq 23: validation and the L = 0 / L = 1 cases.

    Subclasses implement ``_fit`` and ``_predict``, called only with L >= 2
    examples, and :meth:`from_conf` when they take settings from the
    ``database`` section; each is registered by name in
    :data:`cmpx.registry.GENERALIZERS` (or named by its ``module:Class``).

    Attributes
    ----------
    n_samples_ : int
        ``L``, the number of examples fitted.
    n_features_in_ : int
        ``Dc``, the query dimension.
    n_outputs_ : int
        ``K``, the number of weights per example.
    """

    @classmethod
    def from_conf(cls, database, seed: int, query_scale: np.ndarray | None = None):
        """The generalizer a run uses, from the config: here ``cls()``, no settings.

        Parameters
        ----------
        database : cmpx.config.DatabaseConf
            The config's ``database`` section.
        seed : int
            The run's seed (``seed``).
        query_scale : ndarray, shape (Dc,), or None
            What each query component is divided by so that it spans the
            layout's extent in metres (:func:`cmpx.protocols.query_scale`);
            None: the queries are positions [m].

        Returns
        -------
        Generalizer
            Unfitted.
        """
        return cls()

    def fit(self, C, W):
        """Fit F on the database's examples.

        Parameters
        ----------
        C : array_like, shape (L, Dc)
            Query points ``c_k`` of eq 22 [m]. L may be 0 or 1 (see the
            module docstring).
        W : array_like, shape (L, K)
            Their weights, flattened, in their own units ([Nm] for TP
            weights).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            If the shapes do not match, the query dimension is 0, or a value
            is not finite.
        """
        C, W = _check_fit(C, W)
        self.n_samples_ = C.shape[0]
        self.n_features_in_ = C.shape[1]
        self.n_outputs_ = W.shape[1]
        self._C = C.copy()
        self._W = W.copy()
        if self.n_samples_ >= 2:
            self._fit(self._C, self._W)
        return self

    def predict(self, C_new, return_std: bool = False):
        """Predict the weights at new query points: F(c) of eq 23.

        Parameters
        ----------
        C_new : array_like, shape (Q, Dc)
            Query points [m].
        return_std : bool
            Also return the standard deviation.

        Returns
        -------
        mean : ndarray, shape (Q, K)
            Predicted weights, in the units of the fitted W.
        std : ndarray, shape (Q, K)
            Their standard deviation, same units; only if ``return_std``.

        Raises
        ------
        NotFittedError
            If :meth:`fit` was not called.
        ValueError
            If C_new is not 2-D, has another dimension than the fitted C, or
            is not finite.
        """
        if not hasattr(self, "n_outputs_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet; call fit first")
        C_new = np.asarray(C_new, dtype=np.float64)
        if C_new.ndim != 2:
            raise ValueError(f"predict expects C_new (Q, Dc), got shape {C_new.shape}")
        if self.n_samples_ > 0 and C_new.shape[1] != self.n_features_in_:
            raise ValueError(
                f"C_new has dimension {C_new.shape[1]}, the generalizer was fitted on "
                f"{self.n_features_in_}"
            )
        if not np.all(np.isfinite(C_new)):
            raise ValueError("C_new must be finite")
        q, k = C_new.shape[0], self.n_outputs_
        if self.n_samples_ == 0:
            mean, std = np.zeros((q, k)), np.zeros((q, k))
        elif self.n_samples_ == 1:
            mean, std = np.repeat(self._W, q, axis=0), np.zeros((q, k))
        else:
            mean, std = self._predict(C_new)
            mean, std = np.reshape(mean, (q, k)), np.reshape(std, (q, k))
        return (mean, std) if return_std else mean

    def _fit(self, C: np.ndarray, W: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _predict(self, C_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError


class MeanGeneralizer(Generalizer):
    """Baseline F: the mean of the database's examples, whatever the query.

    ``predict`` gives the column mean of W, (Q, K); the std is the sample
    standard deviation of W (ddof = 1), the same for every query.

    Attributes
    ----------
    mean_ : ndarray, shape (K,)
        Column mean of W (L >= 2).
    std_ : ndarray, shape (K,)
        Column sample standard deviation of W (L >= 2).
    """

    def _fit(self, C, W):
        self.mean_ = W.mean(axis=0)
        self.std_ = W.std(axis=0, ddof=1)

    def _predict(self, C_new):
        q = C_new.shape[0]
        return np.tile(self.mean_, (q, 1)), np.tile(self.std_, (q, 1))


class GPRGeneralizer(Generalizer):
    """F of eq 23 by Gaussian process regression (the paper's choice, ref [7]).

    Kernel ``ConstantKernel * RBF(anisotropic, one length scale per query
    dimension) + WhiteKernel`` with ``normalize_y=True``: each output column is
    centred and scaled to unit variance before the fit, so the large common part of
    the TPs is the prior mean, and ``constant_value`` / ``noise_level`` (and their
    bounds) are in units of a column's spread.  All K outputs share one set of
    hyper-parameters, fitted by maximising the summed log marginal likelihood
    (``n_restarts_optimizer`` extra starts drawn with ``random_state``, so a seed
    gives identical predictions).

    Inputs are not rescaled unless ``query_scale`` is given: the RBF kernel is
    stationary, so centring the queries changes nothing, and the anisotropic length
    scales (optimised in log space) absorb each dimension's scale.  Length scales
    and their bounds are therefore in metres; the defaults suit holes about 5 cm
    apart spanning some 20 cm.  A query component in other units (a tool mass in
    kg) is divided by its ``query_scale`` entry first, so that it spans a similar
    extent and the same bounds and initial length scale fit it.

    Parameters
    ----------
    length_scale : float or sequence of float, shape (Dc,)
        Initial RBF length scale(s) [m]; a scalar is used for every query
        dimension.
    length_scale_bounds : tuple of 2 float
        Bounds of the length scales [m].
    constant_value : float
        Signal variance of the normalised outputs (dimensionless).
    constant_value_bounds : tuple of 2 float
        Its bounds.
    noise_level : float
        WhiteKernel variance of the normalised outputs (the scatter of the
        learned TPs about a smooth map, e.g. where learning stopped once
        e_p < e_c, eq 21).
    noise_level_bounds : tuple of 2 float
        Its bounds.
    n_restarts_optimizer : int
        Extra optimiser starts.
    random_state : int or None
        Seed of the extra starts.
    std_includes_noise : bool
        True: the std is that of a new noisy example (sklearn's convention,
        the white noise included); False: the std of the smooth map (latent
        function).
    alpha : float
        Jitter added to the kernel diagonal.
    query_scale : sequence of float, shape (Dc,), or None
        Each query component is divided by it before the kernel sees it (in
        its unit per metre); None: no scaling (the queries are metres).

    Attributes
    ----------
    gpr_ : GaussianProcessRegressor
        The fitted regressor (L >= 2, as all attributes below).
    kernel_ : sklearn kernel
        The fitted kernel.
    log_marginal_likelihood_ : float
        Summed over the K outputs, at the fitted hyper-parameters.
    hyperparameters_at_bounds_ : list of str
        Names of hyper-parameters that ended on a bound (sklearn's warning
        about this is silenced, see ``_fit``).
    optimizer_runs_ : list of dict
        One per optimiser start: status, message, fun, projected_gradient,
        stationary (see ``_optimize``).
    """

    def __init__(
        self,
        length_scale: float | Sequence[float] = 0.1,
        length_scale_bounds: tuple[float, float] = (1e-2, 1e1),
        constant_value: float = 1.0,
        constant_value_bounds: tuple[float, float] = (1e-3, 1e3),
        noise_level: float = 1e-2,
        noise_level_bounds: tuple[float, float] = (1e-8, 1e0),
        n_restarts_optimizer: int = 3,
        random_state: int | None = 0,
        std_includes_noise: bool = True,
        alpha: float = 1e-10,
        query_scale: Sequence[float] | None = None,
    ) -> None:
        self.length_scale = length_scale
        self.length_scale_bounds = length_scale_bounds
        self.constant_value = constant_value
        self.constant_value_bounds = constant_value_bounds
        self.noise_level = noise_level
        self.noise_level_bounds = noise_level_bounds
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = random_state
        self.std_includes_noise = std_includes_noise
        self.alpha = alpha
        self.query_scale = query_scale

    @classmethod
    def from_conf(cls, database, seed: int, query_scale: np.ndarray | None = None):
        """``database.gpr_restarts`` extra starts drawn from ``seed``, and the query
        scale (see :meth:`Generalizer.from_conf`)."""
        params = {"n_restarts_optimizer": database.gpr_restarts, "random_state": seed}
        if query_scale is not None:
            params["query_scale"] = np.asarray(query_scale).tolist()
        return cls(**params)

    def _scaled(self, C: np.ndarray) -> np.ndarray:
        if self.query_scale is None:
            return C
        scale = np.asarray(self.query_scale, dtype=np.float64)
        if scale.shape != (C.shape[1],) or not np.all(scale > 0):
            raise ValueError(f"query_scale must be {C.shape[1]} positive values, "
                             f"got {self.query_scale!r}")
        return C / scale

    def _make_kernel(self, dc: int):
        ls = np.broadcast_to(np.asarray(self.length_scale, dtype=np.float64), (dc,)).copy()
        return C_(self.constant_value, self.constant_value_bounds) * RBF(
            ls, self.length_scale_bounds
        ) + WhiteKernel(self.noise_level, self.noise_level_bounds)

    def _fit(self, C, W):
        self.optimizer_runs_ = []
        gpr = GaussianProcessRegressor(
            kernel=self._make_kernel(C.shape[1]),
            alpha=self.alpha,
            optimizer=self._optimize,
            normalize_y=True,
            n_restarts_optimizer=self.n_restarts_optimizer,
            random_state=self.random_state,
        )
        with warnings.catch_warnings():
            # Only sklearn's "close to the specified bound" notice is silenced: it is
            # expected here (noise-free data drive the WhiteKernel to its lower
            # bound; a query dimension along which the TPs barely change drives its
            # length scale to the upper one), and it is recorded below instead.
            warnings.filterwarnings(
                "ignore", message=r".*close to the specified (upper|lower) bound.*",
                category=ConvergenceWarning,
            )
            gpr.fit(self._scaled(C), W)
        self.gpr_ = gpr
        self.kernel_ = gpr.kernel_
        self.log_marginal_likelihood_ = float(gpr.log_marginal_likelihood_value_)
        self.hyperparameters_at_bounds_ = self._at_bounds(gpr.kernel_)
        best = min(self.optimizer_runs_, key=lambda run: run["fun"])
        if not best["stationary"]:
            warnings.warn(
                f"GPR hyper-parameter optimisation ended away from a stationary point "
                f"({best['message']}; projected gradient {best['projected_gradient']:.3g}); "
                f"the kernel {gpr.kernel_} may be poor",
                ConvergenceWarning,
                stacklevel=3,
            )

    def _optimize(self, obj_func, initial_theta, bounds):
        """L-BFGS-B as sklearn runs it, judging convergence by the projected gradient.

        With (nearly) noise-free outputs the kernel matrix is ill-conditioned and
        L-BFGS-B's line search often ends "ABNORMAL" right at the optimum (measured:
        projected gradient < 1e-3 and the same likelihood as a cleanly converged
        restart), which sklearn reports as a failure.  Here a run counts as converged
        when the gradient of -log marginal likelihood w.r.t. the log hyper-parameters,
        projected onto the bounds, is below 1e-3 * max(1, |f|); ``fit`` warns only if
        the selected (best) run fails that test.  Every run is kept in
        ``optimizer_runs_``.
        """
        res = scipy.optimize.minimize(obj_func, initial_theta, method="L-BFGS-B", jac=True,
                                      bounds=bounds)
        x, g = res.x, np.asarray(res.jac, dtype=np.float64)
        lo, hi = bounds[:, 0], bounds[:, 1]
        pg = np.where(((x <= lo + 1e-8) & (g > 0)) | ((x >= hi - 1e-8) & (g < 0)), 0.0, g)
        pg_max = float(np.max(np.abs(pg))) if pg.size else 0.0
        self.optimizer_runs_.append({
            "status": int(res.status),
            "message": str(res.message).strip(),
            "fun": float(res.fun),
            "projected_gradient": pg_max,
            "stationary": bool(res.status == 0 or pg_max <= 1e-3 * max(1.0, abs(res.fun))),
        })
        return x, float(res.fun)

    @staticmethod
    def _at_bounds(kernel) -> list[str]:
        hits = []
        theta, bounds = kernel.theta, kernel.bounds  # log space
        names = [h.name for h in kernel.hyperparameters if not h.fixed for _ in range(h.n_elements)]
        for name, t, (lo, hi) in zip(names, theta, bounds, strict=True):
            if t - lo < 1e-2 or hi - t < 1e-2:
                hits.append(name)
        return hits

    def _predict(self, C_new):
        mean, std = self.gpr_.predict(self._scaled(C_new), return_std=True)
        q = C_new.shape[0]
        mean = np.reshape(mean, (q, self.n_outputs_))
        std = np.reshape(std, (q, self.n_outputs_))
        if not self.std_includes_noise:
            # sklearn's variance holds the WhiteKernel's diagonal; take it out in the
            # units of each output column (normalize_y scaled it by y_std**2).
            y_std = getattr(self.gpr_, "_y_train_std", None)
            if y_std is None:  # sklearn internals moved: recompute as normalize_y does
                y_std = self._W.std(axis=0)
                y_std[y_std < 10 * np.finfo(float).eps] = 1.0
            noise = self.kernel_.k2.noise_level * np.asarray(y_std) ** 2
            std = np.sqrt(np.maximum(std**2 - noise, 0.0))
        return mean, std


class LWRGeneralizer(Generalizer):
    """F of eq 23 by locally weighted regression (ref [1], Ude et al. 2010).

    For a query q each example k gets the Gaussian weight
    ``a_k = exp(-|c_k - q|^2 / (2 h^2))`` (h = ``bandwidth`` in metres, a scalar or
    one per query dimension); a locally affine model ``W ~ b0 + B (c - q)`` is fitted
    by weighted least squares and evaluated at q, i.e. the estimate is b0.  The
    slopes B (not b0) carry a ridge penalty ``ridge * sum_k a_k`` (in coordinates
    scaled by h, so ``ridge`` is dimensionless): where the neighbours cannot
    determine a plane (too few, or collinear) the fit falls back smoothly to the
    locally weighted mean instead of blowing up.  Weights are rescaled so the
    nearest example has weight 1, which leaves the fit unchanged and avoids
    underflow far from the data (there the estimate tends to the nearest example).

    The std is the weighted RMS of the local fit's residuals at the examples,
    ``sqrt(sum_k a_k r_k^2 / sum_k a_k)`` per output: the local spread of the data
    about the plane, not a posterior -- it does not grow away from the data.

    Parameters
    ----------
    bandwidth : float or sequence of float, shape (Dc,)
        Kernel width ``h`` [m] (> 0), a scalar or one per query dimension.
    ridge : float
        Dimensionless ridge penalty on the slopes (>= 0).

    Attributes
    ----------
    bandwidth_ : ndarray, shape (Dc,)
        The bandwidth per query dimension [m] (L >= 2).

    Raises
    ------
    ValueError
        At :meth:`fit` (with L >= 2), if a bandwidth is not > 0 or the ridge
        is negative.
    """

    def __init__(self, bandwidth: float | Sequence[float] = 0.05, ridge: float = 1e-3) -> None:
        self.bandwidth = bandwidth
        self.ridge = ridge

    @classmethod
    def from_conf(cls, database, seed: int, query_scale: np.ndarray | None = None):
        """``database.lwr_bandwidth`` [m], times the query scale per component
        (see :meth:`Generalizer.from_conf`)."""
        if query_scale is None:
            return cls(bandwidth=database.lwr_bandwidth)
        return cls(bandwidth=(database.lwr_bandwidth * np.asarray(query_scale)).tolist())

    def _fit(self, C, W):
        h = np.broadcast_to(np.asarray(self.bandwidth, dtype=np.float64), (C.shape[1],)).copy()
        if not np.all(h > 0):
            raise ValueError(f"bandwidth must be > 0, got {self.bandwidth!r}")
        if not self.ridge >= 0:
            raise ValueError(f"ridge must be >= 0, got {self.ridge!r}")
        self.bandwidth_ = h

    def _predict(self, C_new):
        C, W, h = self._C, self._W, self.bandwidth_
        dc = C.shape[1]
        mean = np.empty((C_new.shape[0], W.shape[1]))
        std = np.empty_like(mean)
        penalty = np.eye(dc + 1)
        penalty[0, 0] = 0.0
        for i, q in enumerate(C_new):
            u = (C - q) / h  # (L, Dc), dimensionless
            r2 = np.sum(u**2, axis=1)
            a = np.exp(-0.5 * (r2 - r2.min()))
            X = np.hstack([np.ones((C.shape[0], 1)), u])
            XtA = X.T * a
            lhs = XtA @ X + self.ridge * a.sum() * penalty
            beta = np.linalg.lstsq(lhs, XtA @ W, rcond=None)[0]  # lstsq: ridge may be 0
            mean[i] = beta[0]
            resid = W - X @ beta
            std[i] = np.sqrt(a @ resid**2 / a.sum())
        return mean, std


def make_generalizer(name: str, **params) -> Generalizer:
    """The generalizer called ``name``, built with ``params``.

    Parameters
    ----------
    name : str
        A name of :data:`cmpx.registry.GENERALIZERS` (``"gpr"``, ``"lwr"``,
        ``"mean"``), or the ``"module:Class"`` of a generalizer of your own.
    **params
        Constructor parameters of that class.

    Returns
    -------
    Generalizer
        Unfitted.

    Raises
    ------
    cmpx.errors.ConfigError
        If ``name`` is not a known generalizer (a ValueError).
    """
    return GENERALIZERS.load(name)(**params)


class Estimate(NamedTuple):
    """An initial estimate ``[w_q, w_tau]`` from F (eq 23).

    For one query (Dc,) the shapes are as below; for Q queries (Q, Dc) every
    field gains a leading Q axis.

    Attributes
    ----------
    w_q : ndarray, shape (D, Nq)
        DMP weights (eq 4).
    w_tau : ndarray, shape (N, M)
        TP weights (eq 12) [Nm].
    w_q_std : ndarray, shape (D, Nq)
        Standard deviation of ``w_q``.
    w_tau_std : ndarray, shape (N, M)
        Standard deviation of ``w_tau`` [Nm].
    """

    w_q: np.ndarray
    w_tau: np.ndarray
    w_q_std: np.ndarray
    w_tau_std: np.ndarray


def estimate_initial(database, query, generalizer="gpr", parts=("w_q", "w_tau"),
                     **params) -> Estimate:
    """Generalize the database to ``query``: the initial [w_q, w_tau] of eq 23.

    Parameters
    ----------
    database : Database
        H of eq 22 (``cmpx.database.store.Database``), L examples.
    query : array_like, shape (Dc,) or (Q, Dc)
        Query point(s) ``c`` [m].
    generalizer : str or generalizer instance
        A name for ``make_generalizer`` (with ``params``) or an estimator, which is
        cloned, never modified.
    parts : tuple of str
        Which of ``"w_q"``, ``"w_tau"`` to fit; a part left out is None in the
        estimate (the protocols need only the TP, and a fit costs as much as
        the other's). Each part is fitted on its own, so leaving one out
        does not change the other.
    **params
        Constructor parameters, only with a generalizer name.

    Returns
    -------
    Estimate
        ``w_q`` (D, Nq), ``w_tau`` (N, M) [Nm] and their stds; with a leading
        Q axis for a (Q, Dc) query; None for a part not in ``parts``.

    Raises
    ------
    TypeError
        If ``params`` are given with a generalizer instance.
    ValueError
        If the query is not (Dc,) or (Q, Dc), or its dimension is not the
        database's.

    Notes
    -----
    The DMP weights and the TP weights are fitted as two separate problems: with
    a GP, one joint fit would force one set of hyper-parameters onto weights of
    different units and smoothness.  An empty database gives zeros (the paper's
    initial TP without prior knowledge) with zero std.
    """
    if isinstance(generalizer, str):
        proto = make_generalizer(generalizer, **params)
    else:
        if params:
            raise TypeError("params are only accepted with a generalizer name")
        proto = generalizer
    q = np.asarray(query, dtype=np.float64)
    single = q.ndim <= 1
    q = np.atleast_2d(q) if q.ndim <= 1 else q
    if q.ndim != 2:
        raise ValueError(f"query must be (Dc,) or (Q, Dc), got shape {np.shape(query)}")
    if database.query_dim is not None and q.shape[1] != database.query_dim:
        raise ValueError(f"query has dimension {q.shape[1]}, database has {database.query_dim}")

    C = database.queries
    if C.shape[1] == 0:
        C = np.zeros((0, q.shape[1]))
    n_q = q.shape[0]
    shapes = {
        "w_q": tuple(database.dmp_shape or (0, 0)),
        "w_tau": (database.n_kernels, database.n_dofs),
    }
    out = {}
    for key, W in zip(("w_q", "w_tau"), database.flat_weights(), strict=True):
        if key not in parts:
            out[key] = (None, None)
            continue
        if W.shape[1] == 0:
            mean, std = np.zeros((n_q, 0)), np.zeros((n_q, 0))
        else:
            mean, std = clone(proto).fit(C, W).predict(q, return_std=True)
        mean = mean.reshape(n_q, *shapes[key])
        std = std.reshape(n_q, *shapes[key])
        out[key] = (mean[0], std[0]) if single else (mean, std)
    return Estimate(out["w_q"][0], out["w_tau"][0], out["w_q"][1], out["w_tau"][1])
