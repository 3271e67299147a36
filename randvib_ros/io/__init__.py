"""Files and names to core objects (SI at this boundary), and results to JSON-ready data."""
