"""rerun_sink: the bus to Rerun, for people to watch."""
