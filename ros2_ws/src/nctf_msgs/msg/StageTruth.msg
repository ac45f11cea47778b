# Ground truth of the emulated stage, for analysis only: a real stage cannot measure
# this, and the controller and tuner must not use it. Published by ballscrew_sim with
# the StageState of the same sample. SI units: m, m/s, rad, rad/s, N, N m.
# Model (paper Fig. 2b): rotary inertia J (motor + screw) driven by Km*i, friction and
# viscous torque on it; table mass M tied to the screw's linear displacement
# (lead/2pi)*theta by the screw/nut spring Kn and damper Cn.

std_msgs/Header header            # stamp: sim time of sample k (s)
uint64 sample_index               # k, as in the StageState of the same sample

float64 table_position_m          # true table position x (m), no noise, no quantisation
float64 table_velocity_m_s        # true table velocity dx/dt (m/s)
float64 motor_angle_rad           # true motor/screw angle theta since reset (rad)
float64 motor_velocity_rad_s      # true motor/screw angular velocity (rad/s)
float64 screw_position_m          # screw linear displacement (lead/2pi)*theta (m)
float64 screw_velocity_m_s        # its rate (lead/2pi)*omega (m/s)
float64 friction_torque_n_m       # nonlinear friction torque Tfric on the screw (N m),
                                  # viscous Csd*omega excluded; sign opposes motion
float64 viscous_torque_n_m        # viscous torque Csd*omega (N m)
float64 screw_nut_force_n         # force of the screw/nut on the table (N):
                                  # Kn*(screw - table) + Cn*(screw rate - table rate)
float64 friction_state            # internal state of the friction law (e.g. LuGre bristle
                                  # deflection, rad); 0 for laws without one
string friction_condition         # friction condition in force (e.g. "cold", "warm")
