"""MasterRobot: a master device's pose increments, motion-scaled and clutched, drive the slave.

Two sources of master poses feed the same :class:`MasterRobot`:

* :class:`SimulatedMasterDevice` — a second device in the diagram whose handle the simulated
  surgeon moves (or a ``TrajectorySource`` of poses);
* :func:`AddLcmMaster` — ``lcmt_drake_signal`` messages on an LCM channel, so that a real
  master (or a bridge from one) can connect. Each message carries ``val`` =
  [qw, qx, qy, qz, x, y, z] or [qw, qx, qy, qz, x, y, z, clutch] — the master handle's pose in
  its base frame (unit quaternion; m) and optionally the clutch pedal (1 engaged, 0 released)
  — with ``coord`` naming those entries (see :data:`POSE_COORDS`) and ``timestamp`` the
  sender's clock in microseconds, increasing from message to message.
  :func:`MakeMasterMessage` builds one.

A pose is a 7-vector [qw, qx, qy, qz, x, y, z] (MultibodyPlant's free-body order).
"""

import math

import numpy as np
from drake import lcmt_drake_signal
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem

from vf_drake.checks import finite_positive
from vf_drake.errors import ScenarioError
from vf_drake.geometry import twist
from vf_drake.inputs.config import MasterConfig
from vf_drake.lcm_bus import Subscriber

#: The ``coord`` names of a master message's entries; the clutch entry is optional.
POSE_COORDS = ("qw", "qx", "qy", "qz", "x", "y", "z")
CLUTCH_COORD = "clutch"

# MasterRobot's discrete state layout.
_QUAT, _P = slice(0, 4), slice(4, 7)
_SAMPLE_TIME, _ARRIVAL, _ANCHORED = 7, 8, 9
_TWIST = slice(10, 16)
_VALID = 16
_STATE_SIZE = 17


def PoseVector(X: RigidTransform) -> np.ndarray:
    """The 7-vector [qw, qx, qy, qz, x, y, z] of a pose."""
    q = X.rotation().ToQuaternion()
    return np.r_[q.w(), q.x(), q.y(), q.z(), X.translation()]


def PoseFromVector(pose) -> RigidTransform | None:
    """The pose of a 7-vector, or None if it is not finite or its quaternion is not ≈ unit."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (7,) or not np.all(np.isfinite(pose)):
        return None
    length = float(np.linalg.norm(pose[:4]))
    if abs(length - 1.0) > 1e-3:
        return None
    return RigidTransform(Quaternion(pose[:4] / length), pose[4:])


class MasterRobot(LeafSystem):
    """Master pose increments → the slave's desired velocity, with motion scaling and a clutch.

    Each control period: if a new master sample has arrived since the last one, the increment
    between the two samples, ΔX = X_k X_{k−1}⁻¹ (rotation ΔR = R_k R_{k−1}ᵀ as an angle-axis
    vector, translation Δp = p_k − p_{k−1}), re-expressed in world, scaled and divided by the
    time between the samples, is the command until the next sample. The first sample after the
    clutch engages, the input becomes valid or the input returns from being stale only anchors
    the master (no jump).

    .. pydrake_system::

        name: MasterRobot
        input_ports:
        - master_pose
        - master_time (optional)
        - master_valid (optional)
        - clutch (optional)
        output_ports:
        - user_input
        - user_input_valid
        - user_input_fault

    Input ports:
        master_pose: The master handle's pose in its base frame B, [qw, qx, qy, qz, x, y, z]
            (unit quaternion; m), size 7.
        master_time: The time the pose was sampled (s), size 1; a sample is new when it
            increases. Unconnected: every period is a new sample, taken now.
        master_valid: Size 1; ≥ 0.5 means the pose is usable. Unconnected means always.
        clutch: Size 1; ≥ 0.5 engaged (master motion moves the slave). Unconnected means
            ``config.clutch``.

    Output ports (from state, updated every period):
        user_input: The desired spatial velocity of the task's command frame, [ω; v] in world
            (rad/s, m/s), size 6: ``angular_scale`` · R_WB ΔR-vector / Δt and
            ``scale`` · R_WB Δp / Δt.
        user_input_valid: 1 while the pose is valid, the clutch engaged and the last sample
            at most ``timeout`` old; else 0 (the robot holds); size 1.
        user_input_fault: Why ``user_input_valid`` is 0 (abstract str), or "": the pose not
            valid, the clutch released, or no new sample for how long; for the controller's
            ``user_input_fault``, which names it in the hold's report.

    Args:
        config: A :class:`~vf_drake.inputs.config.MasterConfig` (scale, angular_scale,
            world_from_master_rpy, timeout, clutch).
        period: The update period (s), normally the control period.
    """

    def __init__(self, config: MasterConfig, period: float):
        super().__init__()
        finite_positive(period, "the master's period", "s", error=ScenarioError)
        self.config = config
        self.period = float(period)
        self._R_WB = RotationMatrix(RollPitchYaw(config.world_from_master_rpy)).matrix()
        self._pose = self.DeclareVectorInputPort("master_pose", 7)
        self._time = self.DeclareVectorInputPort("master_time", 1)
        self._valid = self.DeclareVectorInputPort("master_valid", 1)
        self._clutch = self.DeclareVectorInputPort("clutch", 1)
        initial = np.zeros(_STATE_SIZE)
        initial[_SAMPLE_TIME] = initial[_ARRIVAL] = -math.inf
        self._state = self.DeclareDiscreteState(initial)
        self.DeclareVectorOutputPort("user_input", 6, self._CalcUserInput, {self.xd_ticket()})
        self.DeclareVectorOutputPort("user_input_valid", 1, self._CalcValid, {self.xd_ticket()})
        self.DeclareAbstractOutputPort(
            "user_input_fault", lambda: AbstractValue.Make(""), self._CalcFault
        )
        # At start the master anchors on its first pose, so the first tick is already valid.
        self.DeclareInitializationDiscreteUpdateEvent(self._Update)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._Update)

    def _flag(self, port, context, default: bool) -> bool:
        if not port.HasValue(context):
            return default
        value = port.Eval(context)[0]
        return bool(math.isfinite(value) and value >= 0.5)

    def _Update(self, context, discrete_state):
        x = discrete_state.get_vector(self._state).value().copy()
        now = context.get_time()
        timed = self._time.HasValue(context)
        sample_time = self._time.Eval(context)[0] if timed else now
        X_BM = PoseFromVector(self._pose.Eval(context))
        usable = not self._Unusable(context, X_BM, sample_time)
        new = usable and (not timed or sample_time > x[_SAMPLE_TIME])
        if new:
            x[_ARRIVAL] = now
        fresh = now - x[_ARRIVAL] <= self.config.timeout + 1e-9
        if not (usable and fresh):
            x[_ANCHORED] = 0.0
            x[_TWIST] = 0.0
            x[_VALID] = 0.0
        elif new:
            dt = sample_time - x[_SAMPLE_TIME]
            if x[_ANCHORED] > 0.5 and dt > 0:
                x[_TWIST] = self._Twist(x, X_BM, dt)
            else:
                x[_TWIST] = 0.0  # (re-)anchor: the first sample only sets the reference
            x[_QUAT] = PoseVector(X_BM)[:4]
            x[_P] = X_BM.translation()
            x[_SAMPLE_TIME] = sample_time
            x[_ANCHORED] = 1.0
            x[_VALID] = 1.0
        discrete_state.get_mutable_vector(self._state).SetFromVector(x)

    def _Twist(self, x, X_BM, dt) -> np.ndarray:
        """The scaled, world-expressed twist of the increment from the stored sample to X_BM."""
        R_last = RotationMatrix(Quaternion(x[_QUAT] / np.linalg.norm(x[_QUAT])))
        delta = (X_BM.rotation() @ R_last.inverse()).ToAngleAxis()
        rotation_B = delta.angle() * delta.axis()
        translation_B = X_BM.translation() - x[_P]
        c = self.config
        return twist(
            c.angular_scale * (self._R_WB @ rotation_B) / dt,
            c.scale * (self._R_WB @ translation_B) / dt,
        )

    def _Unusable(self, context, X_BM, sample_time: float) -> str:
        """Why this period's sample may not be used, or ""."""
        if not self._flag(self._valid, context, True):
            return "no master message, or one of the wrong layout"
        if X_BM is None or not math.isfinite(sample_time):
            return "the master's pose is not finite or not a unit quaternion"
        if not self._flag(self._clutch, context, self.config.clutch):
            return "the master's clutch is released"
        return ""

    def _CalcFault(self, context, output):
        x = context.get_discrete_state(self._state).value()
        if x[_VALID] >= 0.5:
            output.set_value("")
            return
        sample_time = self._time.Eval(context)[0] if self._time.HasValue(context) else 0.0
        why = self._Unusable(context, PoseFromVector(self._pose.Eval(context)), sample_time)
        age = context.get_time() - x[_ARRIVAL]
        if not math.isfinite(age):
            why = "no master pose yet" + (f" ({why})" if why else "")
        elif not why:
            why = (
                f"no new master pose for {age * 1e3:.3g} ms (timeout "
                f"{self.config.timeout * 1e3:.3g} ms)"
            )
        output.set_value(why)

    def _CalcUserInput(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._state).value()[_TWIST])

    def _CalcValid(self, context, output: BasicVector):
        output.SetFromVector([context.get_discrete_state(self._state).value()[_VALID]])


class SimulatedMasterDevice(LeafSystem):
    """A master device in the diagram: its handle moves at the twist the hand gives it.

    .. pydrake_system::

        name: SimulatedMasterDevice
        input_ports:
        - master_twist
        output_ports:
        - master_pose

    Input ports:
        master_twist: The handle's spatial velocity [ω; v] in the master's base frame B
            (rad/s, m/s), size 6 (e.g. :class:`~vf_drake.inputs.surgeon.HandOnMaster`).

    Output ports:
        master_pose: X_BM as [qw, qx, qy, qz, x, y, z] (m), size 7, from state.

    Args:
        period: The integration (sampling) period (s).
        X_BM0: The handle's initial pose; identity by default.
    """

    def __init__(self, period: float, X_BM0: RigidTransform | None = None):
        super().__init__()
        self.period = float(period)
        initial = PoseVector(X_BM0 if X_BM0 is not None else RigidTransform())
        self._twist = self.DeclareVectorInputPort("master_twist", 6)
        self._state = self.DeclareDiscreteState(initial)
        self.DeclareStateOutputPort("master_pose", self._state)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._Integrate)

    def _Integrate(self, context, discrete_state):
        h = self.period
        V = self._twist.Eval(context)
        X = PoseFromVector(context.get_discrete_state(self._state).value())
        omega = V[:3]
        angle = float(np.linalg.norm(omega)) * h
        R = X.rotation()
        if angle > 0:
            R = RotationMatrix(AngleAxis(angle, omega / np.linalg.norm(omega))) @ R
        X_next = RigidTransform(R, X.translation() + h * V[3:])
        discrete_state.get_mutable_vector(self._state).SetFromVector(PoseVector(X_next))


class LcmMasterReceiver(LeafSystem):
    """Decodes the latest ``lcmt_drake_signal`` master message for :class:`MasterRobot`.

    .. pydrake_system::

        name: LcmMasterReceiver
        input_ports:
        - message
        output_ports:
        - master_pose
        - master_time
        - master_valid
        - clutch

    Input ports:
        message: The latest message (abstract ``lcmt_drake_signal``), from an
            ``LcmSubscriberSystem``.

    Output ports:
        master_pose: [qw, qx, qy, qz, x, y, z] (m), size 7.
        master_time: The message's timestamp in seconds, size 1.
        master_valid: 1 if a message has arrived and its layout is right (``dim`` 7 or 8 and
            ``coord`` = :data:`POSE_COORDS` [+ ``clutch``]), else 0; size 1.
        clutch: The message's clutch entry, or 1 (engaged) if it has none; size 1.
    """

    def __init__(self):
        super().__init__()
        self._message = self.DeclareAbstractInputPort(
            "message", AbstractValue.Make(lcmt_drake_signal())
        )
        self.DeclareVectorOutputPort("master_pose", 7, self._CalcPose)
        self.DeclareVectorOutputPort("master_time", 1, self._CalcTime)
        self.DeclareVectorOutputPort("master_valid", 1, self._CalcValid)
        self.DeclareVectorOutputPort("clutch", 1, self._CalcClutch)

    def _decode(self, context):
        """Returns (values, timestamp_s) of a well-formed message, or None."""
        message = self._message.Eval(context)
        coords = tuple(message.coord)
        if message.dim not in (7, 8) or len(message.val) != message.dim:
            return None
        expected = POSE_COORDS + ((CLUTCH_COORD,) if message.dim == 8 else ())
        if coords != expected:
            return None
        return np.asarray(message.val, dtype=float), message.timestamp * 1e-6

    def _CalcPose(self, context, output: BasicVector):
        decoded = self._decode(context)
        output.SetFromVector(decoded[0][:7] if decoded else np.r_[1.0, np.zeros(6)])

    def _CalcTime(self, context, output: BasicVector):
        decoded = self._decode(context)
        output.SetFromVector([decoded[1] if decoded else -math.inf])

    def _CalcValid(self, context, output: BasicVector):
        output.SetFromVector([1.0 if self._decode(context) else 0.0])

    def _CalcClutch(self, context, output: BasicVector):
        decoded = self._decode(context)
        output.SetFromVector([decoded[0][7] if decoded and len(decoded[0]) == 8 else 1.0])


def MakeMasterMessage(
    X_BM: RigidTransform, time: float, clutch: bool | None = None
) -> lcmt_drake_signal:
    """A master pose message for :func:`AddLcmMaster` (what a master's bridge publishes).

    Args:
        X_BM: The handle's pose in the master's base frame (m).
        time: The sample time (s); the message carries it in microseconds.
        clutch: The clutch pedal, or None to leave it out (engaged).
    """
    message = lcmt_drake_signal()
    values = list(PoseVector(X_BM))
    coords = list(POSE_COORDS)
    if clutch is not None:
        values.append(1.0 if clutch else 0.0)
        coords.append(CLUTCH_COORD)
    message.dim = len(values)
    message.val = values
    message.coord = coords
    message.timestamp = round(time * 1e6)
    return message


def AddLcmMaster(builder, master: MasterRobot, lcm, *, name: str = "master_lcm"):
    """Feeds ``master`` from LCM messages on ``master.config.channel``.

    Adds an ``LcmInterfaceSystem`` (which pumps ``lcm`` as the simulation advances), an
    ``LcmSubscriberSystem`` for ``lcmt_drake_signal`` and a :class:`LcmMasterReceiver`, and
    connects the receiver's pose, time, validity and clutch to ``master``. Staleness is
    ``master``'s timeout: no new message for ``config.timeout`` seconds clears the validity.

    Args:
        builder: The DiagramBuilder holding ``master``.
        master: The :class:`MasterRobot`.
        lcm: A ``pydrake.lcm.DrakeLcm`` (e.g. ``DrakeLcm("memq://")``).
        name: The prefix of the added systems' names.

    Returns:
        The LcmInterfaceSystem.
    """
    interface = builder.AddNamedSystem(name, LcmInterfaceSystem(lcm))
    subscriber = builder.AddNamedSystem(
        f"{name}.subscriber",
        Subscriber(master.config.channel, lcmt_drake_signal, interface),
    )
    receiver = builder.AddNamedSystem(f"{name}.receiver", LcmMasterReceiver())
    builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("message"))
    for port in ("master_pose", "master_time", "master_valid", "clutch"):
        builder.Connect(receiver.GetOutputPort(port), master.GetInputPort(port))
    return interface
