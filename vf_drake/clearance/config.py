"""A scenario's ``keep_clear:`` list: the robot kept clear of its environment in every phase.

Any scenario may ask that some robot geometry keep a distance from its surroundings — the tool
from a table or the patient block, the arm from the phantom — whatever its task::

    keep_clear:
      - name: tool_clear_of_plate
        robot_bodies: [tool]          # default: every body of the scenario's tool
        forbidden: [plate]            # phantom keys or body names; default: the environment
        min_distance: 0.002           # d_min (m)

Each entry becomes a :class:`~vf_drake.fixtures.keep_clear.KeepClear` fixture added to every
phase of the task (:func:`AddToPhases`), so it is enforced by the same program as the task's
fixtures and its error is logged and scored like theirs (``fixture.<name>``, mm).
"""

from dataclasses import dataclass, field

from vf_drake.checks import non_negative, positive
from vf_drake.clearance.query import BROADPHASES, NARROWPHASES
from vf_drake.errors import FixtureError, ScenarioError, format_choices
from vf_drake.fixtures.base import RECOVERIES
from vf_drake.fixtures.keep_clear import KeepClear, _find_bodies
from vf_drake.problem import Phase


@dataclass
class KeepClearConfig:
    """One ``keep_clear:`` entry (SI units).

    Attributes:
        name: The fixture's name (unique among the task's fixtures).
        robot_bodies: Bodies whose collision geometry is kept clear (``model::body`` to
            disambiguate); empty means every body of the scenario's tool.
        forbidden: Phantom keys (from the scenario's ``phantoms``) and/or body names whose
            collision geometry is forbidden; empty means the environment — every body
            welded to the world (phantoms, tables, the robot's base) except the robot bodies.
        min_distance: d_min (m).
        influence_distance: Pairs farther apart are ignored (m); empty = d_min + 1 mm.
        max_pairs: Rows of the bound, the closest pairs first.
        recovery: ``approach`` (a pair inside d_min may not get closer) or ``strict``.
        weight: The objective weight of pushing a pair inside d_min back out (1e3: more than
            any user input, which is weighted 1).
        correction_speed: How fast a pair inside d_min is pushed out (m/s); empty = default.
        capture_distance: From how far inside d_min a pair is pushed out on its own (m);
            empty = the default, 2 mm (deeper, it may only get farther, as the user moves).
        approach_time: τ (s): 0 lets a step take a pair right to d_min; τ > 0 slows the
            approach within v·τ of it, so that a real servo's lag does not carry it inside.
        broadphase: ``bounds`` or ``scene_graph`` (see :mod:`vf_drake.clearance.query`).
        narrowphase: ``exact`` or ``scene_graph``.
    """

    name: str = ""
    robot_bodies: list[str] = field(default_factory=list)
    forbidden: list[str] = field(default_factory=list)
    min_distance: float = 0.002
    influence_distance: float | None = None
    max_pairs: int = 8
    recovery: str = "approach"
    weight: float = 1e3
    correction_speed: float | None = None
    capture_distance: float | None = None
    approach_time: float = 0.0
    broadphase: str = "bounds"
    narrowphase: str = "exact"

    def check(self, fail, prefix: str) -> None:
        """Calls ``fail(field, message)`` on the first value out of range."""
        if not self.name:
            fail(f"{prefix}name", "a keep_clear entry needs a name")
        non_negative(fail, f"{prefix}min_distance", self.min_distance, upper=0.1)
        if self.influence_distance is not None:
            positive(fail, f"{prefix}influence_distance", self.influence_distance, upper=0.2)
            if self.influence_distance <= self.min_distance:
                fail(
                    f"{prefix}influence_distance",
                    f"must exceed min_distance ({self.min_distance:g} m); got "
                    f"{self.influence_distance!r}",
                )
        if (
            isinstance(self.max_pairs, bool)
            or not isinstance(self.max_pairs, int)
            or not 1 <= self.max_pairs <= 64
        ):
            fail(f"{prefix}max_pairs", f"must be an integer from 1 to 64; got {self.max_pairs!r}")
        for name, value, choices in (
            ("recovery", self.recovery, RECOVERIES),
            ("broadphase", self.broadphase, BROADPHASES),
            ("narrowphase", self.narrowphase, NARROWPHASES),
        ):
            if value not in choices:
                fail(f"{prefix}{name}", f"must be {format_choices(choices)}; got {value!r}")
        positive(fail, f"{prefix}weight", self.weight)
        if self.correction_speed is not None:
            positive(fail, f"{prefix}correction_speed", self.correction_speed, upper=1.0)
        if self.capture_distance is not None:
            non_negative(fail, f"{prefix}capture_distance", self.capture_distance)
        non_negative(fail, f"{prefix}approach_time", self.approach_time, upper=1.0)


def BuildKeepClear(config: KeepClearConfig, plant, scene, *, field_name: str) -> KeepClear:
    """The fixture of one ``keep_clear:`` entry, on the controller's plant.

    Args:
        config: The entry.
        plant: The controller's plant.
        scene: Its :class:`~vf_drake.scene.Scene` (the tool and phantom model instances).
        field_name: e.g. ``"keep_clear[0]"``, for error messages.

    Raises:
        ScenarioError: naming ``field_name`` and what is wrong.
    """
    robot = list(config.robot_bodies)
    if not robot:
        if scene.tool is None:
            raise ScenarioError(
                f"field '{field_name}.robot_bodies': the scenario has no tool; name the bodies"
            )
        robot = _scoped_bodies(plant, scene.tool)
    forbidden = None
    try:
        if config.forbidden:
            forbidden = []
            for name in config.forbidden:
                if name in scene.phantoms:
                    forbidden += _scoped_bodies(plant, scene.phantoms[name])
                else:  # looked up here, so that the message names this entry's key
                    forbidden += _find_bodies(plant, config.name, "forbidden", [name])
        return KeepClear(
            config.name,
            plant,
            robot,
            forbidden,
            min_distance=config.min_distance,
            influence_distance=config.influence_distance,
            max_pairs=config.max_pairs,
            recovery=config.recovery,
            weight=config.weight,
            correction_speed=config.correction_speed,
            capture_distance=config.capture_distance,
            approach_time=config.approach_time,
            broadphase=config.broadphase,
            narrowphase=config.narrowphase,
        )
    except FixtureError as e:
        raise ScenarioError(f"field '{field_name}': {e}") from None


def AddToPhases(phases: list, fixtures: list) -> list:
    """The phases with ``fixtures`` appended to each (the same objects in every phase).

    Raises:
        ScenarioError: A fixture has the name of one of the task's.
    """
    if not fixtures:
        return list(phases)
    taken = {f.name for p in phases for f in p.fixtures}
    for fixture in fixtures:
        if fixture.name in taken:
            raise ScenarioError(
                f"field 'keep_clear': '{fixture.name}' is also the name of a fixture of the task"
            )
    return [Phase(p.name, list(p.fixtures) + list(fixtures), p.goals) for p in phases]


def _scoped_bodies(plant, instance) -> list[str]:
    """``model::body`` names of a model instance's bodies that have collision geometry."""
    model = plant.GetModelInstanceName(instance)
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(instance)]
    return [f"{model}::{b.name()}" for b in bodies if plant.GetCollisionGeometriesForBody(b)]
