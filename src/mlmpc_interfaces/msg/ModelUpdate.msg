# theta_hat / d_hat trajectories of the LPV model for one batch (one value per sample
# interval), with the MPC's batch-to-batch memory: the input the plant applied in the
# previous batch (delta u of the memory is its first difference from u_init).
std_msgs/Header header
string campaign
uint32 batch            # the batch the model is for
uint32 attempt          # the attempt of that batch it is pushed for
float64[] theta_hat     # (n_samples,)
float64[] d_hat         # (n_samples,)
float64[] u_ff          # (n_samples,) feed-forward input (ILC), or empty
float64[] b_hat         # (n_samples,) input gain of Eq. 26 (RBD: alpha_Q), or empty: b = theta_hat (reactor)
float64[] u_prev        # (n_samples,) applied input of the previous batch, or empty: the MPC's own memory
bool theta_known        # theta_hat was taken from plant truth (Method 1 as in the paper)
string method           # estimator that produced it (m1, m1_ls, m2, m3, ilmpc, ilc, none, nmpc)
string mac
