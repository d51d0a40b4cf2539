"""recorder: the bus to MCAP (issue 10; the service and its commands are still to come)."""
