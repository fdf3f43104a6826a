"""The chi-square quantile and distribution function from :mod:`scipy.special`.

The same formulas as ``scipy.stats.chi2.ppf`` / ``.cdf`` (bit-identical results), without importing
:mod:`scipy.stats` — most of a second — or paying its per-call argument handling (tens of microseconds,
on every gate of every sighting).
"""

from __future__ import annotations

import numpy as np
from scipy import special

__all__ = ["chi2_cdf", "chi2_ppf"]


def chi2_ppf(p, df):
    """Quantile of the chi-square distribution with ``df`` degrees of freedom at probability ``p``."""
    return 2.0 * special.gammaincinv(np.asarray(df, dtype=float) / 2.0, p)


def chi2_cdf(x, df):
    """Distribution function of the chi-square distribution with ``df`` degrees of freedom at ``x``."""
    return special.chdtr(df, x)
