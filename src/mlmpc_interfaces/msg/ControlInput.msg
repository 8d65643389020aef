# The input the MPC proposes for sample k, to be held over [t_k, t_k+1) by the plant.
# What the plant actually applied is in the next Measurement (u_applied, input_status).
std_msgs/Header header
string campaign
uint32 batch
uint32 attempt
uint32 sample
float64[] u           # manipulated inputs (reactor: [Tj degC])
string status         # OSQP status, or "fallback:<reason>"
bool fallback         # true when u is the fallback input, not a QP solution
float64 solve_us      # QP update + solve wall time, microseconds
builtin_interfaces/Time measurement_stamp  # header.stamp of the measurement this answers
string mac
