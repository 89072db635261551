"""The absorber's design: an optimizer over parameters, judged on load cases (issue 13)."""
