"""The compiled event-driven integrator (DOP853 with located impacts) and its tableau."""
