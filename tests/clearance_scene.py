"""A small scene for the clearance tests: the Steady Hand with the straight tool, and obstacles.

At q = 0 the tool points straight down; its shaft (capsule r = 1.5 mm) runs from the tip at
(0, 0, 0.29) m to z = 0.3785 m, its handle (cylinder r = 8 mm) above. Obstacles are welded to
the world, each on its own body, given as (name, shape, X_WB); a HalfSpace goes on the world
body instead (SceneGraph must not move one: see ``MovingHalfSpaces``).
"""

import numpy as np
from pydrake.geometry import Box, Capsule, HalfSpace, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from vf_drake.model_paths import MakeParser
from vf_drake.problem import TickContext

#: The default obstacle: a box whose −x face is 0.8 mm from the shaft's surface at q = 0.
WALL = (
    "wall",
    Box(0.01, 0.02, 0.04),
    RigidTransform(RollPitchYaw(0.02, -0.03, 0.05), [0.0015 + 0.0008 + 0.005, 0.0, 0.32]),
)


def MakeClearanceScene(obstacles=(WALL,), sinus=False, half_spaces_on_world=True):
    """Returns (diagram, plant, tick) with the obstacles welded to the world.

    Args:
        obstacles: (name, shape, X_WB) of each obstacle body.
        half_spaces_on_world: Register a HalfSpace on the world body (else on its own welded
            body, which ClearanceQuery refuses).
        sinus: Also add the sinus phantom, its path_00 at the tip (as in sinus_path.yaml).
    """
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = MakeParser(plant)
    parser.AddModels(url="package://vf_drake/steady_hand/steady_hand.sdf")
    parser.AddModels(url="package://vf_drake/tools/straight_tool.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.WeldFrames(plant.GetFrameByName("tool_flange"), plant.GetFrameByName("tool"))
    instance = plant.AddModelInstance("obstacles")
    for name, shape, X_WB in obstacles:
        if isinstance(shape, HalfSpace) and half_spaces_on_world:
            plant.RegisterCollisionGeometry(
                plant.world_body(), X_WB, shape, f"{name}_collision", CoulombFriction(1.0, 1.0)
            )
            continue
        body = plant.AddRigidBody(name, instance, SpatialInertia.SolidSphereWithMass(0.1, 0.01))
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
        plant.RegisterCollisionGeometry(
            body, RigidTransform(), shape, f"{name}_collision", CoulombFriction(1.0, 1.0)
        )
    if sinus:
        parser.AddModels(url="package://vf_drake/phantoms/sinus_passage.sdf")
        plant.WeldFrames(
            plant.world_frame(),
            plant.GetFrameByName("sinus_passage"),
            RigidTransform([-3.99972611e-05, -2.27875699e-05, 0.2211256518]),
        )
    plant.Finalize()
    diagram = builder.Build()
    root = diagram.CreateDefaultContext()
    tick = TickContext(plant, plant.GetMyMutableContextFromRoot(root))
    tick.root = root  # keeps the root context alive with the tick
    return diagram, plant, tick


def ObstacleBody(plant, name):
    """The body of the obstacle ``name``: its own, or the world body for a half-space."""
    return plant.GetBodyByName(name) if plant.HasBodyNamed(name) else plant.world_body()


def SetQ(tick, q) -> None:
    """Sets the tick's configuration."""
    tick.plant.SetPositions(tick.plant_context, np.asarray(q, dtype=float))


__all__ = [
    "WALL",
    "Box",
    "Capsule",
    "HalfSpace",
    "MakeClearanceScene",
    "ObstacleBody",
    "SetQ",
    "Sphere",
]
