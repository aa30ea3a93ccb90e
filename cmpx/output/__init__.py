"""What a run writes: CSV tables and the MCAP log (I/O only; no simulation here)."""
