"""Parameter sweeps: sweep files, parallel runs, the results table and the plots."""
