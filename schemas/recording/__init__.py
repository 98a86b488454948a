"""Layer 1, the recording format on disk: session layout, the MCAP writer and reader.

See docs/file-format.md for every topic and file.
"""
