# Start and end of a batch, published by the plant.
uint8 START=0
uint8 END=1
std_msgs/Header header
uint32 batch
uint8 event
uint32 n_samples
uint32 missed_samples   # samples the plant advanced without a fresh input (END only)
string scenario_json    # the batch's scenario (plant changes, initial conditions), JSON
