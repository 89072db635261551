# The paper's double-stop pendulum absorber (Fig. 6): Omega = lambda = 1.5 rad/s,
# omega = 0.75 rad/s, alpha = 0.1 rad, mu = 0.04, r = 0.6, b = 0.1 1/s, p0 = 0.5 N/kg, from rest.
# ROS 2 parameter file: `ros2 run pendimpact_ros sim --ros-args --params-file THIS`;
# `simulate THIS` and `sweep` read the same file. Values are SI.
pendimpact_sim:
  ros__parameters:
    structure:
      mass: 1.0                 # m1 [kg]; with 1 kg the numbers are the paper's
      natural_frequency: 1.5    # lambda = sqrt(k/m1) [rad/s]
      damping: 0.1              # b = d/m1 [1/s]
    excitation:
      amplitude: 0.5            # P0 [N]
      frequency: 1.5            # Omega [rad/s] (resonance of the bare structure)
    absorber:
      type: double              # stops at +-alpha
      mass_ratio: 0.04          # mu = m2/m1 [-]
      restitution: 0.6          # r [-]
      pendulum_frequency: 0.75  # omega = sqrt(g/l) [rad/s], so l = g/omega^2 = 17.44 m
      clearance_angle: 0.1      # alpha [rad], tan(alpha) = c/l
    model:
      gravity: 9.81             # g [m/s^2]
      formulation: exact        # exact (Lagrange) or paper (the paper's eq. (5))
      integrator: event         # event (RK 8(5,3) + located impacts) or euler (paper eq. (7))
      rtol: 1.0e-9              # relative tolerance per step [-]
      atol: 1.0e-12             # absolute tolerance per step [m, rad, m/s, rad/s]
    initial:
      state: [0.0, 0.0, 0.0, 0.0]  # x [m], dx/dt [m/s], phi [rad], dphi/dt [rad/s]: at rest
    sim:
      real_time_factor: 1.0     # simulated s per wall s; 0 = as fast as possible
      publish_rate: 100.0       # joint_states and main_mass/accel [Hz of simulated time]
      publish_clock: true       # publish /clock
