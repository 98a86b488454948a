"""The HTML report of a session (``grasplog report``)."""
