"""The two learners: `learner_node` is the live one, and with `-p supervise:=false` (the
passive learner's older spelling) the passive one, which is also an executable of its own."""
import rclpy  # no skip: a suite without ROS must fail, not pass

from mlmpc_bringup.nodes import executable
from mlmpc_learner.learner_node import learner
from mlmpc_learner.live_node import LiveLearnerNode
from mlmpc_learner.passive_node import PassiveLearnerNode


def build(*ros_args):
    node = learner(cli_args=['--ros-args', *ros_args], use_global_arguments=False)
    try:
        return type(node), node.get_name()
    finally:
        node.destroy_node()


def test_learner_node_starts_the_learner_its_parameters_ask_for():
    rclpy.init()
    try:
        assert build() == (LiveLearnerNode, 'learner')
        assert build('-p', 'supervise:=true') == (LiveLearnerNode, 'learner')
        assert build('-p', 'supervise:=false') == (PassiveLearnerNode, 'learner')
    finally:
        rclpy.shutdown()


def test_the_passive_learner_is_an_executable_of_its_own():
    assert executable('mlmpc_learner', 'passive_learner_node').endswith('passive_learner_node')
    assert executable('mlmpc_learner', 'learner_node').endswith('learner_node')


def test_run_models_keep_the_old_model_when_refused_or_when_the_estimator_fails():
    from types import SimpleNamespace

    import numpy as np

    from mlmpc_core.data import LpvModel
    from mlmpc_learner.run_models import RunModels

    K = 3

    class Estimator:
        fail = False

        def update(self, data, model):
            if self.fail:
                raise ValueError('singular')
            return model.copy(batch=data.batch + 1)

        def initial_model(self):
            return LpvModel(1, np.full(K, 0.09), np.zeros(K))

    est = Estimator()
    m1 = est.initial_model()
    models = RunModels(est, None, (m1, np.zeros(K)))
    models.accepted()
    data = SimpleNamespace(batch=1, u=np.ones((K, 1)))
    assert models.learned(data) == '' and models.ran_on is m1
    assert models.candidate[0].batch == 2 and np.array_equal(models.candidate[1], np.ones(K))
    models.refused('theta_hat[0] outside the bounds', 2)
    assert models.run[0].batch == 2 and models.run[1] is models.candidate[1]
    assert models.model_update == 'kept: theta_hat[0] outside the bounds'
    est.fail = True
    assert models.learned(SimpleNamespace(batch=2, u=np.ones((K, 1)))) == 'ValueError: singular'
    assert models.candidate[0].batch == 3 and models.model_update.startswith('kept: ValueError')
