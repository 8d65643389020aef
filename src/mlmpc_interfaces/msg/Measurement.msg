# One sample of the plant, published every sample (k = 0 .. n_samples).
# header.stamp is the plant's sim time (the same clock it publishes on /clock).
std_msgs/Header header
uint32 batch          # batch index i, 1-based
uint32 sample         # sample index k inside the batch, 0-based
float64 t             # minutes from batch start
float64[] y           # measured outputs (reactor: [T degC])
float64[] x           # measured states where measurable (reactor: [T degC, CA mol/l])
