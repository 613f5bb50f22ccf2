"""Where a task frame is, for the input systems that need only poses (no Jacobian)."""

from pydrake.math import RigidTransform

from vf_drake.kinematics import TaskFrame, _find_frame


class FramePlacement:
    """The pose of a :class:`~vf_drake.kinematics.TaskFrame`, cheaper than its full kinematics.

    Args:
        plant: A finalized plant.
        task_frame: The frame.

    Raises:
        ModelError: The frame's parent is not in the plant (the message lists the valid ones).
    """

    def __init__(self, plant, task_frame: TaskFrame):
        self._frame = _find_frame(plant, task_frame.parent_frame, task_frame.model_instance)
        self._X_PF = task_frame.X_PF

    def X_WF(self, plant_context) -> RigidTransform:
        """The frame's pose in world (m) at the positions set in ``plant_context``."""
        return self._frame.CalcPoseInWorld(plant_context) @ self._X_PF
