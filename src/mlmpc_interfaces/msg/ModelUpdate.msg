# theta_hat / d_hat trajectories of the LPV model for one batch (one value per sample interval).
std_msgs/Header header
uint32 batch            # the batch the model is for
float64[] theta_hat     # (n_samples,)
float64[] d_hat         # (n_samples,)
float64[] u_ff          # (n_samples,) feed-forward input (ILC), or empty
float64[] b_hat         # (n_samples,) input gain of Eq. 26 (RBD: alpha_Q), or empty: b = theta_hat (reactor)
bool theta_known        # theta_hat was taken from plant truth (Method 1 as in the paper)
string method           # estimator that produced it (m1, m1_ls, m2, m3, ilmpc, ilc, none, nmpc)
