"""Sinks that run in child processes (the recorder, the Rerun view) and their hand-over."""
