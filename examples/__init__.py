"""Example controllers (``--controller examples.gap_merger:CONTROLLER`` from the repository root)."""
