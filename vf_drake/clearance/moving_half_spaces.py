"""Half-spaces SceneGraph would move: refused, because FCL's tree can crash on them.

SceneGraph keeps the proximity geometry of every frame but the world's in FCL's dynamic AABB
tree. A half-space's box there is unbounded; updating the tree with it can corrupt it and crash
the process on a later pose update (Drake issue #19263). This happens for a half-space on any
body, a welded one included: an SDF ``<plane>`` on a ``<static>`` model's link. Measured here: the
clearance tests' scene, with its floor on a welded body, segfaulted in FinalizePoseUpdate after a
few hundred poses, at a different pose each run. A half-space on the world frame is anchored and
safe.
"""

from pydrake.geometry import HalfSpace, Role


def MovingHalfSpaces(inspector) -> list[str]:
    """The names of the half-spaces with a proximity role that are not on the world frame.

    Args:
        inspector: SceneGraph's model inspector.
    """
    world = inspector.world_frame_id()
    return [
        inspector.GetName(g)
        for g in inspector.GetAllGeometryIds(Role.kProximity)
        if isinstance(inspector.GetShape(g), HalfSpace) and inspector.GetFrameId(g) != world
    ]


def MovingHalfSpaceMessage(names: list[str]) -> str:
    """The error for :func:`MovingHalfSpaces`' answer: what is wrong and what to do."""
    return (
        f"the half-space collision geometry {', '.join(repr(n) for n in names)} is not on the "
        "world frame: "
        "SceneGraph's collision engine can crash the process on a half-space that moves with a "
        "body, a welded or <static> one included (Drake issue #19263). Use a large Box instead, "
        "or register the HalfSpace on the world body"
    )
