"""recorder: the bus to MCAP (issue 10): one channel per key, JSON with JSON Schemas."""
