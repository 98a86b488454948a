"""Top layer: the ``grasplog`` command line (thin commands over the library packages)."""

from __future__ import annotations
