# Position reference for the table, in the laser's frame.

std_msgs/Header header        # stamp: sim time from which the reference holds (s)
float64 position_m            # reference position r (m)
float64 velocity_m_s          # reference velocity (m/s), 0 for step references;
                              # informative only, NCTF uses position_m alone
