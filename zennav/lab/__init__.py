"""The research floor of the CLI: planning queries, lockstep simulation, experiments and
benchmarks (`zennav plan`, `simulate`, `experiment`, `bench`). It may use the operator
floor (``zennav``'s errors, progress, figures); the operator floor never imports it."""
