"""Layer 0, the ground floor: errors, geometry, the in-hand state, atomic files.

Imports nothing of grasplog's; everything else may import it.
"""
