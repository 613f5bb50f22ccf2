"""RelaxButton: the "relax constraints" action as a Meshcat button, for any input source.

The joystick has its own relax button (and a gamepad's); a force sensor or a master has none.
A robot held by a fixture it can no longer get back within (``FIXTURE_LOST`` under a servo's
steady sag) then has no way out but a restart. With Meshcat this button is that way out.
"""

from pydrake.systems.framework import LeafSystem

from vf_drake.inputs.meshcat_buttons import RELAX_BUTTON, Toggled

#: How often the button's clicks are read (s): a person cannot click twice within it.
POLL_PERIOD = 0.01


class RelaxButton(LeafSystem):
    """Relaxes the fixtures from one click of a Meshcat button until the next.

    .. pydrake_system::

        name: RelaxButton
        output_ports:
        - relax

    Output ports:
        relax: 1 while relaxed (an odd number of clicks since initialization), else 0; size 1.
            For the controller's ``relax`` input: the fixtures then only keep their errors from
            growing, and the user brings the tool back.

    Args:
        meshcat: The Meshcat to add the button ("Relax constraints") to.
        poll_period: How often the clicks are read (s).
    """

    def __init__(self, meshcat, *, poll_period: float = POLL_PERIOD):
        super().__init__()
        self._meshcat = meshcat
        meshcat.AddButton(RELAX_BUTTON)
        self._clicks = self.DeclareDiscreteState(1)
        self._relaxed = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("relax", self._relaxed)
        self.DeclareInitializationDiscreteUpdateEvent(self._Initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(poll_period, 0.0, self._Poll)

    def _Initialize(self, context, discrete_state):
        """Starts unrelaxed, counting the clicks from now on."""
        discrete_state.get_mutable_value(self._clicks)[0] = self._Clicks()
        discrete_state.get_mutable_value(self._relaxed)[0] = 0.0

    def _Poll(self, context, discrete_state):
        clicks = self._Clicks()
        counted = int(context.get_discrete_state(self._clicks).get_value()[0])
        relaxed = context.get_discrete_state(self._relaxed).get_value()[0] > 0.5
        discrete_state.get_mutable_value(self._relaxed)[0] = float(
            Toggled(relaxed, clicks, counted)
        )
        discrete_state.get_mutable_value(self._clicks)[0] = clicks

    def _Clicks(self) -> int:
        return self._meshcat.GetButtonClicks(RELAX_BUTTON)


def AddRelaxButton(builder, meshcat):
    """Adds a :class:`RelaxButton` named ``relax_button``; returns its ``relax`` port."""
    return builder.AddNamedSystem("relax_button", RelaxButton(meshcat)).GetOutputPort("relax")
