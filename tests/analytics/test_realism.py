"""The AUC-over-time check responds to where the outcome information is."""

import numpy as np
import pytest
from grasplog.analytics.realism import auc_over_time, prefix_auc
from grasplog.schemas.ground.errors import DataError


def test_auc_grows_when_the_outcome_shows_late():
    rng = np.random.default_rng(0)
    success = rng.random(300) < 0.4
    t = np.linspace(0, 1, 40)
    late = (t > 0.6).astype(float)
    sig = rng.normal(0, 1, (300, 40, 3)) + 1.5 * success[:, None, None] * late[None, :, None]
    scores = auc_over_time(sig, success, fractions=(0.25, 1.0))
    assert scores[0.25] < 0.65  # nothing there yet
    assert scores[1.0] > 0.9


def test_auc_needs_both_classes():
    with pytest.raises(DataError):
        prefix_auc(np.zeros((20, 4, 2)), np.zeros(20, bool), 1.0)
