# The paper's classical impact absorber (Fig. 12): a mass m2 = mu m1 in a cavity of the
# main mass, free to move c = 1 m either way from the centre. Omega = lambda = 1.5 rad/s,
# mu = 0.04, r = 0.6, b = 0.1 1/s, p0 = 0.5 N/kg, from rest. The paper reports four
# impacts per period in this case.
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
      type: classical           # impactor between walls at y = -c and y = +c
      mass_ratio: 0.04          # mu = m2/m1 [-]
      restitution: 0.6          # r [-]
      gap: 1.0                  # c, centre to each wall [m]
    model:
      formulation: exact        # the paper's eq. (8) is exact for this absorber
      integrator: event         # event (RK 8(5,3) + located impacts) or euler (paper eq. (7))
      rtol: 1.0e-9              # relative tolerance per step [-]
      atol: 1.0e-12             # absolute tolerance per step [m, m/s]
    initial:
      state: [0.0, 0.0, 0.0, 0.0]  # x [m], dx/dt [m/s], y [m], dy/dt [m/s]: at rest, centred
    sim:
      real_time_factor: 1.0     # simulated s per wall s; 0 = as fast as possible
      publish_rate: 100.0       # joint_states and main_mass/accel [Hz of simulated time]
      publish_clock: true       # publish /clock
