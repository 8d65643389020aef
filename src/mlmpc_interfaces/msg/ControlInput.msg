# The input for sample k, held over [t_k, t_k+1) by the plant.
std_msgs/Header header
uint32 batch
uint32 sample
float64[] u           # manipulated inputs (reactor: [Tj degC])
string status         # OSQP status, or "fallback:<reason>"
bool fallback         # true when u is the fallback input, not a QP solution
float64 solve_us      # QP update + solve wall time, microseconds
builtin_interfaces/Time measurement_stamp  # header.stamp of the measurement this answers
