# The paper's claims as tests/test_reproduction.py asserts them, on campaigns with the
# adaptation on (every ML-MPC method; the nmpc bound as it is; IL-MPC on a constant
# plant, 12 batches). docs/LEARNING.md, "The paper's claims with the adaptation on".
#   mlmpc-study run studies/learning/claims.yaml --out runs/learning/claims
base: ../../config/reactor_default.yaml
set: {output.figures: false}
zip:
  - label: [nmpc, m1, m2, m3, ilmpc, none, ilmpc_const]
    learner.method: [nmpc, m1, m2, m3, ilmpc, none, ilmpc]
    mpc.online_adaptation: [false, true, true, true, true, true, true]
    batches: [10, 10, 10, 10, 10, 10, 12]
    reactor.theta_schedule: [{1: 0.09, 7: 0.05}, {1: 0.09, 7: 0.05}, {1: 0.09, 7: 0.05},
                             {1: 0.09, 7: 0.05}, {1: 0.09, 7: 0.05}, {1: 0.09, 7: 0.05},
                             {1: 0.09}]
