# One sample of the plant, published every sample (k = 0 .. n_samples).
# header.stamp is the plant's sim time (the same clock it publishes on /clock).
# It also says what the plant applied over the interval that ended at this sample, so the
# record holds what the plant did, never what the MPC proposed.
uint8 INPUT_NONE=0      # k = 0: no interval has ended yet
uint8 INPUT_FRESH=1     # the MPC's input for sample k-1, in time and valid
uint8 INPUT_HELD=2      # no input in time (missed): the plant held its safe input
uint8 INPUT_REJECTED=3  # an input came but was malformed: the plant held its safe input
uint8 INPUT_OPERATOR_HOLD=4  # an operator held the unit (ISA-88 HELD): its safe input
std_msgs/Header header
string campaign         # campaign id (mlmpc_ros.auth)
uint32 batch            # batch index i, 1-based
uint32 attempt          # run of this batch, 1-based (a batch aborted by a fault runs again)
uint32 sample           # sample index k inside the batch, 0-based
float64 t               # minutes from batch start
float64[] y             # measured outputs (reactor: [T degC])
float64[] x             # measured states where measurable (reactor: [T degC, CA mol/l])
float64[] u_applied     # input held over [t_k-1, t_k); empty at k = 0
uint8 input_status      # INPUT_* of that interval
string phase            # the plant's ISA-88 phase state for the interval from this sample
string mac              # HMAC-SHA256 (hex) over the message with mac empty
