# Internal signals of nctf_controller for one sample, for analysis and tuning.
# NCTF (paper Sec. 3): e = reference - position; up = de/dt - (NCT error rate at e);
# u = uo + ui with uo = KP*up and d(ui)/dt = KI*up, ui frozen by the conditionally-freeze
# antiwindup (Eq. 6). SI units: m, m/s, A.

# Modes (string constants carry no trailing comment: rosidl would take it as the value):
# idle: output 0 A; open_loop: constant open-loop current; p_nctf: NCTF with the
# proportional element only (KPu search); nctf: full PI NCTF (antiwindup as configured);
# pid: conventional PID baseline on the position error.
string MODE_IDLE=idle
string MODE_OPEN_LOOP=open_loop
string MODE_P_NCTF=p_nctf
string MODE_NCTF=nctf
string MODE_PID=pid

std_msgs/Header header            # stamp: sim time of the sample (s)
uint64 sample_index               # sample_index of the StageState that was used
string mode                       # one of the MODE_* values above

float64 reference_m               # position reference r (m)
float64 position_m                # measured position x used (m)
float64 error_m                   # e = r - x (m)
float64 error_rate_m_s            # de/dt as estimated by the controller (m/s)
float64 nct_rate_m_s              # NCT error rate at the current e (m/s)
float64 up_m_s                    # NCT output up = error_rate - nct_rate (m/s)
float64 uo_a                      # proportional control signal uo (A)
float64 ui_a                      # integral control signal ui (A)
float64 u_a                       # control signal u = uo + ui (A), before saturation
float64 command_a                 # current sent to the stage (A), after the controller's
                                  # own limit (us = 6 A)
bool integrator_frozen            # true when the antiwindup froze the integrator this sample
float64 kp_a_s_per_m              # KP in force (A s/m); 1 A s/mm = 1000 A s/m
float64 ki_a_per_m                # KI in force (A/m)
