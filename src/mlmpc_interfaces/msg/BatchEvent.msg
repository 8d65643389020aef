# Batch life cycle. The plant publishes START / END; the learner MODEL_*, ABORTED and
# CAMPAIGN_DONE (and END when a batch is recorded and summarised: detail = the entry);
# the MPC REPORT when it closes a batch; the launcher NODE_RESTARTED.
uint8 START=0
uint8 END=1
uint8 MODEL_ACCEPTED=2     # the model for `batch` was accepted by the MPC
uint8 MODEL_KEPT=3         # the estimate for `batch` failed or was rejected; the old model stays
uint8 CAMPAIGN_DONE=4
uint8 ABORTED=5            # this attempt of `batch` was abandoned (a fault); it runs again
uint8 REPORT=6             # the MPC's counts for the attempt (dropped messages, fallbacks)
uint8 NODE_RESTARTED=7     # the launcher replaced a node that died (detail: node, exit code)
uint8 PHASE=8              # the plant's ISA-88 phase state changed (detail: the change)
uint8 STOPPED=9            # an operator STOPped this attempt; it is kept, never learned from
std_msgs/Header header
string campaign
uint32 batch
uint32 attempt
uint8 event
uint32 n_samples
uint32 missed_samples      # END: samples the plant advanced without a fresh input
string detail_json         # START: scenario; END: loop latency, truth; MODEL_*: summary entry / reason
string mac
