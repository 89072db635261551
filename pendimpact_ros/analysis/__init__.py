"""
Nonlinear dynamics of the absorber: periodic orbits, continuation, attractors, sections.

Pure Python on top of the core (numpy, scipy, matplotlib for the plots): every motion
comes from :class:`pendimpact_ros.core.simulator.Simulator`; what the analysis adds is
the linearisation of the stroboscopic map (``monodromy``), Newton shooting (``orbit``),
parameter continuation with a continuous excitation phase (``continuation``), basins of
attraction (``attractors``) and Poincare sections (``sections``).
"""
