"""Output: VTK snapshots, resolved case, summary (and later probes and checkpoints)."""
