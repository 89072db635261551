# The structure without absorber: the baseline of every "how much does it help" figure.
# Steady amplitude p0 / sqrt((lambda^2 - Omega^2)^2 + (b Omega)^2) = 3.333 m here.
# ROS 2 parameter file: `ros2 run pendimpact_ros sim --ros-args --params-file THIS`;
# `simulate THIS` and `sweep` read the same file. Values are SI.
pendimpact_sim:
  ros__parameters:
    structure:
      mass: 1.0                 # m1 [kg]
      natural_frequency: 1.5    # lambda = sqrt(k/m1) [rad/s]
      damping: 0.1              # b = d/m1 [1/s]
    excitation:
      amplitude: 0.5            # P0 [N]
      frequency: 1.5            # Omega [rad/s]
    absorber:
      type: none                # no absorber: s and ds/dt stay 0
    model:
      integrator: event         # event (RK 8(5,3)) or euler (paper eq. (7))
      rtol: 1.0e-9              # relative tolerance per step [-]
      atol: 1.0e-12             # absolute tolerance per step [m, m/s]
    initial:
      state: [0.0, 0.0, 0.0, 0.0]  # x [m], dx/dt [m/s], unused, unused
    sim:
      real_time_factor: 1.0     # simulated s per wall s; 0 = as fast as possible
      publish_rate: 100.0       # joint_states and main_mass/accel [Hz of simulated time]
      publish_clock: true       # publish /clock
