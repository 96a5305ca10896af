"""Run execution: the state machine and its lease, the run task, the supervisor, the Dask
cluster, plain engine calls as tasks, the history a run restores, test-only faults."""
