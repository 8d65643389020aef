"""Every service answer of the graph carries the status callers decide on
(mlmpc_core.answers.AnswerStatus), next to a reason that is only text for people."""
import pytest

from mlmpc_core.answers import AnswerStatus, status_of
from mlmpc_interfaces import srv
from mlmpc_ros.answer import answer

SERVICES = (srv.StartBatch, srv.UpdateModel, srv.GetModel, srv.GetStatus, srv.ChangeNodeState)


@pytest.mark.parametrize('service', SERVICES, ids=lambda s: s.__name__)
def test_each_srv_answer_has_the_status_constants_and_a_reason(service):
    response = service.Response()
    for status in AnswerStatus:
        assert getattr(service.Response, status.name) == status.value
    assert response.status == AnswerStatus.ACCEPTED and response.reason == ''


@pytest.mark.parametrize('service', SERVICES, ids=lambda s: s.__name__)
def test_answer_sets_status_reason_and_the_older_bool_alike(service):
    for status in AnswerStatus:
        response = answer(service.Response(), status, 'any words at all')
        assert status_of(response) is status and response.reason == 'any words at all'
        for flag in ('accepted', 'ok', 'success'):
            if hasattr(response, flag):
                assert getattr(response, flag) is (status == AnswerStatus.ACCEPTED)
