"""A forbidden mesh counts as its convex hull: a concave one is refused.

SceneGraph's signed-distance queries take a ``Mesh``'s convex hull (Drake treats a mesh as
convex for proximity), and so do this package's closed forms. A hollow or concave mesh — a
nasal passage as one tube, a bone with a notch — would then forbid its hollows too: a tool
inside the passage would be "in" the wall, and the robot would hold from the first tick. So a
forbidden ``Mesh`` that encloses less than :data:`HULL_FILL` of its hull's volume is refused,
with the two ways out: split it into convex pieces (``models/phantoms/make_sinus_phantom.py``
does), or declare it convex (``<drake:declare_convex/>`` in SDFormat: a ``Convex`` shape, its
hull then meant).
"""

from pydrake.geometry import CalcVolume, Convex, Mesh

#: The least fraction of its convex hull's volume that a forbidden Mesh must enclose.
HULL_FILL = 0.99


def HollowMeshes(inspector, geometry_ids) -> list[str]:
    """The ``Mesh`` geometries among ``geometry_ids`` that enclose less than :data:`HULL_FILL`
    of their convex hull's volume, each as ``"'name' (62% of its hull)"``; a ``Convex``
    (declared convex) is taken as meant.

    Args:
        inspector: SceneGraph's model inspector.
        geometry_ids: The forbidden geometry.
    """
    found = []
    for gid in geometry_ids:
        shape = inspector.GetShape(gid)
        if type(shape) is not Mesh:
            continue
        hull = CalcVolume(Convex(shape.source(), shape.scale3()))
        if hull <= 0.0:  # flat: the hull is the mesh
            continue
        fill = abs(CalcVolume(shape)) / hull  # a mesh wound inward encloses −V
        if not fill >= HULL_FILL:
            found.append(f"'{inspector.GetName(gid)}' ({fill:.0%} of its hull)")
    return found


def HollowMeshMessage(found: list[str]) -> str:
    """The error for :func:`HollowMeshes`' answer: what is wrong and what to do."""
    return (
        f"the forbidden mesh {', '.join(found)} is not convex, and SceneGraph's distance "
        "queries take a mesh's convex hull, which would forbid its hollows too. Split it into "
        "convex pieces (as models/phantoms/make_sinus_phantom.py does), or declare it convex "
        "(<drake:declare_convex/>) if its hull is the region meant"
    )
