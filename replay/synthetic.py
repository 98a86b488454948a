"""Synthetic grasps with calibrated success probabilities, for tests and benchmarks.

Every grasp has a latent outcome (success with probability ``f``).  Along the grasp the
hand gathers Gaussian evidence whose log-likelihood ratio has independent increments with
cumulative information ``I(t) = information * (t / T)^2``, so a grasp reveals more of its
outcome the further it goes, most of it late; ``p_i`` is the exact posterior
``P(success | evidence up to t_i)``, i.e. what perfectly calibrated models M_i would say.
"""

from __future__ import annotations

import numpy as np
from grasplog.replay.chain import abort_points
from scipy.special import expit, logit


def synthetic_grasps(K: int, n: int, rng, f: float = 0.46, information: float = 9.0):
    """K synthetic grasps with calibrated success probabilities at n abort points.

    Parameters
    ----------
    K : int
        Number of grasps.
    n : int
        Number of abort points ``t_i = i / n`` (``T = 1``).
    rng : numpy.random.Generator
        Source of randomness.
    f : float
        Success rate.
    information : float
        Information ``I(T)`` of the whole signature (``sqrt(I)`` is the separation of the
        two classes' final log-likelihood ratios in standard deviations).

    Returns
    -------
    p : ndarray, shape (K, n)
    success : ndarray of bool, shape (K,)
    """
    success = rng.random(K) < f
    info = information * abort_points(n) ** 2
    d_info = np.diff(np.concatenate(([0.0], info)))
    sign = np.where(success, 1.0, -1.0)[:, None]
    d_llr = rng.normal(sign * d_info / 2, np.sqrt(d_info))
    return expit(logit(f) + np.cumsum(d_llr, axis=1)), success
