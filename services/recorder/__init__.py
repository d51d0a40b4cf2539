"""recorder: the bus to MCAP: one channel per key, JSON with JSON Schemas."""
