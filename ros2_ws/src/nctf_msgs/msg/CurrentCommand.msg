# Motor current command from the controller to the stage's amplifier.
# In lockstep the simulator waits for the command whose sample_index equals the
# StageState it answers, then integrates one sample period with it.

std_msgs/Header header        # stamp: sim time of the StageState this answers (s)
uint64 sample_index           # sample_index of the StageState this command answers
float64 current_a             # commanded motor current (A), before the amplifier limits
