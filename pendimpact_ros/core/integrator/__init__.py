"""
The compiled integrator: numba functions on plain arrays, driven by core/simulator.py.

* ``layout``: the state vector y, the workspace W (indices W_*), the status codes;
* ``vector_field``: dy/dt in free flight and in persistent contact;
* ``tableau``, ``dop853``: the Dormand-Prince 8(5,3) step, its continuous extension of
  order 7 (a polynomial in theta on each step) and the step-size control;
* ``roots``: real roots of a polynomial on [0, 1], isolated between critical points;
* ``events``: gaps, the impact law, contact phases, and locating them in a step;
* ``contact``: compliant contacts (model.contact hunt_crossley, kelvin_voigt): their
  onset, their peak force and penetration on each step, their end, and settling;
* ``outputs``: samples on the time grid, the run's extrema and the steady window;
* ``event_driven``, ``euler``: the two drivers, the event-driven default and the
  paper's explicit Euler scheme.

Nothing outside core/ imports these modules: the simulator is their one user.
"""
