"""Subcommands that live in their own module: each module defines a click ``command``.

``grasplog.cli`` registers every module here automatically, so adding a command never
means editing the CLI entry point.
"""

from __future__ import annotations
