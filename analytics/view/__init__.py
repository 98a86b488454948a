"""The Rerun view of sessions (``grasplog view``); its modules and entity paths: docs/view.md."""
