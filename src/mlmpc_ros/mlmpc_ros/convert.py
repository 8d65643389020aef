"""Messages <-> the core's records. Values are float64 end to end, so a lockstep campaign
through the graph computes with exactly the numbers the offline loop does."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time

from mlmpc_core.data import ControlResult, LpvModel, Measurement
from mlmpc_interfaces.msg import ControlInput, Measurement as MeasurementMsg, ModelUpdate


def stamp(seconds: float) -> Time:
    sec = math.floor(seconds)
    nanosec = int(round((seconds - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=int(sec), nanosec=nanosec)


def stamp_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def measurement_to_msg(m: Measurement, sim_seconds: float, attempt: int = 1,
                       u_applied=None, input_status: int = 0) -> MeasurementMsg:
    """u_applied / input_status: what the plant held over the interval ending at m.k."""
    msg = MeasurementMsg(batch=int(m.batch), attempt=int(attempt), sample=int(m.k),
                         t=float(m.t), y=[float(v) for v in np.ravel(m.y)],
                         x=[float(v) for v in np.ravel(m.x)],
                         u_applied=[] if u_applied is None else
                         [float(v) for v in np.ravel(u_applied)],
                         input_status=int(input_status))
    msg.header.stamp = stamp(sim_seconds)
    msg.header.frame_id = 'plant'
    return msg


def measurement_from_msg(msg: MeasurementMsg) -> Measurement:
    return Measurement(batch=int(msg.batch), k=int(msg.sample), t=float(msg.t),
                       y=np.array(msg.y, dtype=float), x=np.array(msg.x, dtype=float))


def control_to_msg(res: ControlResult, batch: int, attempt: int, k: int,
                   measurement_stamp: Time) -> ControlInput:
    msg = ControlInput(batch=int(batch), attempt=int(attempt), sample=int(k),
                       u=[float(v) for v in np.ravel(res.u)],
                       status=str(res.status), fallback=bool(res.fallback),
                       solve_us=float(res.solve_us), measurement_stamp=measurement_stamp)
    msg.header.stamp = measurement_stamp
    msg.header.frame_id = 'mpc'
    return msg


def control_from_msg(msg: ControlInput) -> ControlResult:
    return ControlResult(u=np.array(msg.u, dtype=float), status=msg.status,
                         solve_us=float(msg.solve_us), fallback=bool(msg.fallback))


def model_to_msg(model: LpvModel, method: str, attempt: int = 1,
                 u_prev=None) -> ModelUpdate:
    """u_prev: the MPC's batch-to-batch memory to go with the model (None: not sent)."""
    def optional(values):  # None travels as an empty array
        return [] if values is None else np.asarray(values, float).reshape(-1).tolist()
    return ModelUpdate(batch=int(model.batch), attempt=int(attempt),
                       theta_hat=model.theta_hat.tolist(), d_hat=model.d_hat.tolist(),
                       u_ff=optional(model.u_ff), b_hat=optional(model.b_hat),
                       u_prev=optional(u_prev), theta_known=bool(model.theta_known),
                       method=method)


def _optional(values):
    return np.array(values, dtype=float) if len(values) else None


def model_from_msg(msg: ModelUpdate) -> LpvModel:
    return LpvModel(batch=int(msg.batch), theta_hat=np.array(msg.theta_hat, dtype=float),
                    d_hat=np.array(msg.d_hat, dtype=float), theta_known=bool(msg.theta_known),
                    u_ff=_optional(msg.u_ff), b_hat=_optional(getattr(msg, 'b_hat', ())))


def memory_from_msg(msg: ModelUpdate):
    """The previous batch's applied input sent with the model, or None."""
    return _optional(getattr(msg, 'u_prev', ()))
