# Batch life cycle. The plant publishes START / END; the learner MODEL_* and CAMPAIGN_DONE.
# The learner publishes END when a batch is recorded and summarised (detail: the entry).
uint8 START=0
uint8 END=1
uint8 MODEL_ACCEPTED=2     # the model for `batch` was accepted by the MPC
uint8 MODEL_KEPT=3         # the estimate for `batch` failed or was rejected; the old model stays
uint8 CAMPAIGN_DONE=4
std_msgs/Header header
uint32 batch
uint8 event
uint32 n_samples
uint32 missed_samples      # END: samples the plant advanced without a fresh input
string detail_json         # START: scenario; END: loop latency, truth; MODEL_*: summary entry / reason
