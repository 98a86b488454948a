"""Paper-A maths: abort-point models (PCA + RVM), the Markov chain of Proposition 1,
the threshold search and the Section V replay protocol; and the live abort-and-retry loop."""

from __future__ import annotations
