"""The Rerun view of sessions: signatures, vision steps, probability traces, 3D world."""
