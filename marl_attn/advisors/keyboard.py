"""The paper's keys in the PyBullet GUI: a person drives (:class:`KeyboardAdvisor`) or steps
in (:class:`marl_attn.advisors.correctors.KeyboardCorrector`), both through :class:`Keyboard`, which
reads what was pressed since the last read and what is held down now."""

from __future__ import annotations

from dataclasses import dataclass

from marl_attn.world.bullet import pybullet as p

FAST, LEFT, RIGHT, MEDIUM, SLOW = range(5)  # the motor actions, in the paper's order

#: The paper's keys: up arrow fast, left arrow left, right arrow right, m medium, s slow.
KEYS = {
    p.B3G_UP_ARROW: FAST,
    p.B3G_LEFT_ARROW: LEFT,
    p.B3G_RIGHT_ARROW: RIGHT,
    ord("m"): MEDIUM,
    ord("s"): SLOW,
}
_PRESSED = p.KEY_WAS_TRIGGERED | p.KEY_IS_DOWN


@dataclass(frozen=True)
class KeyState:
    """What the paper's keys did since the last read (motor actions 0..4, None: no key).

    ``pressed``: the action of the last key pressed or held since then; ``held``: the action
    of a key held down now (``KEY_IS_DOWN``); of several held, one pressed since the last read
    wins, then the first in the order fast, left, right, medium, slow.
    """

    pressed: int | None
    held: int | None


class Keyboard:
    """The paper's keys in a PyBullet GUI window, for the keyboard advisor and corrector.

    ``Keyboard.of_world(world, who)`` takes ``world``'s client, which must be a GUI
    connection (a ``ValueError`` naming ``who`` otherwise), and turns off the GUI's own
    keyboard shortcuts (``s`` would toggle shadows). ``read()`` returns a :class:`KeyState`;
    each read consumes the events since the previous one, so one driver reads a window.
    """

    def __init__(self, client):
        self.client = client

    @classmethod
    def of_world(cls, world, who: str) -> Keyboard:
        info = world.client.getConnectionInfo()
        if info.get("connectionMethod") != p.GUI:
            raise ValueError(
                f"{who} needs the PyBullet GUI: create the env with "
                'render_mode="human" (this world is a DIRECT connection)'
            )
        world.client.configureDebugVisualizer(p.COV_ENABLE_KEYBOARD_SHORTCUTS, 0)
        return cls(world.client)

    def read(self) -> KeyState:
        pressed = None
        held = []
        for key, state in self.client.getKeyboardEvents().items():
            if key not in KEYS:
                continue
            if state & _PRESSED:
                pressed = KEYS[key]
            if state & p.KEY_IS_DOWN:
                held.append((not state & p.KEY_WAS_TRIGGERED, KEYS[key]))
        return KeyState(pressed, min(held)[1] if held else None)


def attach_error(who: str, how: str) -> RuntimeError:
    return RuntimeError(
        f"{who} is not attached to a world: pass it to "
        f'marl_attn.parallel_env(..., render_mode="human", {how})'
    )


class KeyboardAdvisor:
    """A person drives with the paper's keys in the PyBullet GUI (``render_mode="human"``).

    Up arrow fast, left arrow left, right arrow right, ``m`` medium, ``s`` slow. The last
    action chosen is held while no key is pressed; each episode starts with the scenario's
    ``robot.initial_action``. ``attach(world)`` (the env calls it) takes the world's GUI
    window (:class:`Keyboard`).
    """

    name = "keyboard"

    def __init__(self):
        self.keyboard: Keyboard | None = None
        self.initial = MEDIUM
        self.action = MEDIUM

    @property
    def client(self):
        """The GUI client the keys are read from (None before ``attach``)."""
        return None if self.keyboard is None else self.keyboard.client

    def attach(self, world) -> None:
        """Read keys from ``world``'s client, which must be a GUI connection."""
        self.keyboard = Keyboard.of_world(world, "KeyboardAdvisor")
        names = ("fast", "left", "right", "medium", "slow")
        self.initial = names.index(world.scenario.robot.initial_action)
        self.action = self.initial

    def reset(self) -> None:
        """A new episode: back to the initial action."""
        self.action = self.initial

    def __call__(self, truth=None, sensing=None) -> int:
        """The action of the last key pressed (the one before if none is pressed now)."""
        if self.keyboard is None:
            raise attach_error("KeyboardAdvisor", "advisor=KeyboardAdvisor()")
        pressed = self.keyboard.read().pressed
        if pressed is not None:
            self.action = pressed
        return self.action
