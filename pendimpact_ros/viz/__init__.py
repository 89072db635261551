"""The Rerun views, live and from logs."""
