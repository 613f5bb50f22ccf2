"""The Meshcat buttons of the input sources, and how their clicks toggle a state."""

#: The joystick's pause toggle.
PAUSE_BUTTON = "Pause / resume"
#: The user's explicit "relax constraints" action (§22.2.2): the joystick's, or any source's.
RELAX_BUTTON = "Relax constraints"


def Toggled(state: bool, clicks: int, counted: int) -> bool:
    """``state`` after the clicks of a button since it was last read (each click toggles).

    Args:
        state: The state before.
        clicks: The button's click count now (``Meshcat.GetButtonClicks``).
        counted: Its count when it was last read.

    A count below ``counted`` means the button was added again (``Meshcat.AddButton`` resets
    its count): the clicks since then are ``clicks``.
    """
    new = clicks - counted if clicks >= counted else clicks
    return state != bool(new % 2)
