"""The studio's design state and its history (multi-level undo and redo).

A :class:`DesignState` is immutable: the controller's :class:`~qftopt.studio.elements.Shape`, the
prefilter's (or None) and a ``version`` that is strictly increasing within a session (background jobs
are tagged with it: a result is current only if its tag is the version shown). :class:`History`
hands out the versions (:meth:`History.new_state`), keeps the states in order and moves back and
forth; pushing after an undo drops the redo branch; the oldest states are forgotten beyond
``max_depth``. Undo and redo return earlier states with their own versions: a result computed for a
version belongs to that state again when the page returns to it.

Examples
--------
>>> from qftopt.studio.elements import Gain, RealPole, Shape
>>> h = History(DesignState(Shape((Gain(1.0),)), None, 0))
>>> s1 = h.edit(controller=Shape((Gain(2.0), RealPole(1.0))), label="add a pole")
>>> h.undo().version, h.redo().version, s1.version
(0, 1, 1)
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from ..exceptions import InputError
from .elements import Shape

__all__ = ["DesignState", "History", "DEFAULT_MAX_DEPTH"]

#: states a :class:`History` keeps by default
DEFAULT_MAX_DEPTH = 500


@dataclass(frozen=True)
class DesignState:
    """One state of the design: controller, prefilter, version (and a label saying what changed).

    Examples
    --------
    >>> from qftopt.studio.elements import Gain, Shape
    >>> DesignState(Shape((Gain(1.0),)), None, 3).to_dict()["version"]
    3
    """

    controller: Shape
    prefilter: Shape | None = None
    version: int = 0
    label: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.controller, Shape):
            raise InputError(f"DesignState: controller must be a Shape, got {type(self.controller).__name__}")
        if self.prefilter is not None and not isinstance(self.prefilter, Shape):
            raise InputError(f"DesignState: prefilter must be a Shape or None, got {type(self.prefilter).__name__}")
        v = self.version
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise InputError(f"DesignState: version = {v!r} must be an integer >= 0")

    def same_design(self, other: DesignState) -> bool:
        """Whether ``other`` has the same controller and prefilter (whatever the versions).

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> a = DesignState(Shape((Gain(1.0),)), None, 1)
        >>> a.same_design(DesignState(Shape((Gain(1.0),)), None, 7))
        True
        """
        return self.controller == other.controller and self.prefilter == other.prefilter

    def to_dict(self) -> dict[str, Any]:
        """``{"version", "label", "controller": [elements], "prefilter": [elements] | None}``.

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> DesignState(Shape((Gain(2.0),)), None, 1).to_dict()["controller"]
        [{'kind': 'gain', 'k': 2.0}]
        """
        return {"version": self.version, "label": self.label, "controller": self.controller.to_dict(),
                "prefilter": None if self.prefilter is None else self.prefilter.to_dict()}


class History:
    """Undo/redo over design states, with versions handed out in increasing order.

    Parameters
    ----------
    initial : DesignState
        The first state (its version starts the count).
    max_depth : int, default 500
        States kept (the current one included); the oldest are dropped beyond it.

    Examples
    --------
    >>> from qftopt.studio.elements import Gain, Shape
    >>> h = History(DesignState(Shape((Gain(1.0),)), None, 0), max_depth=3)
    >>> for k in (2.0, 3.0, 4.0):
    ...     _ = h.edit(controller=Shape((Gain(k),)))
    >>> len(h), h.current.version, h.can_undo, h.can_redo
    (3, 3, True, False)
    """

    def __init__(self, initial: DesignState, *, max_depth: int = DEFAULT_MAX_DEPTH) -> None:
        if not isinstance(initial, DesignState):
            raise InputError(f"History: the initial state must be a DesignState, got {type(initial).__name__}")
        if isinstance(max_depth, bool) or not isinstance(max_depth, int) or max_depth < 1:
            raise InputError(f"History: max_depth = {max_depth!r} must be an integer >= 1")
        self._states: list[DesignState] = [initial]
        self._pos = 0
        self._max_depth = max_depth
        self._last_version = initial.version

    # ----------------------------------------------------------------- reading
    @property
    def current(self) -> DesignState:
        """The state shown."""
        return self._states[self._pos]

    @property
    def can_undo(self) -> bool:
        """Whether :meth:`undo` has a state to go back to."""
        return self._pos > 0

    @property
    def can_redo(self) -> bool:
        """Whether :meth:`redo` has a state to go forward to."""
        return self._pos < len(self._states) - 1

    @property
    def max_depth(self) -> int:
        """How many states are kept."""
        return self._max_depth

    def __len__(self) -> int:
        return len(self._states)

    def states(self) -> tuple[DesignState, ...]:
        """Every state kept, oldest first (the current one is ``states()[position]``)."""
        return tuple(self._states)

    @property
    def position(self) -> int:
        """Index of the current state in :meth:`states`."""
        return self._pos

    # ----------------------------------------------------------------- changing
    def new_state(self, *, controller: Shape | None = None, prefilter: Shape | None | str = "keep",
                  label: str = "") -> DesignState:
        """A state with the next version: the current one with ``controller`` / ``prefilter`` changed.

        ``prefilter="keep"`` (the default) keeps the current prefilter; ``None`` removes it. The
        state is not pushed (see :meth:`push`, :meth:`edit`).

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> h = History(DesignState(Shape((Gain(1.0),)), None, 4))
        >>> h.new_state(controller=Shape((Gain(2.0),))).version
        5
        """
        cur = self.current
        changes: dict[str, Any] = {"version": self._last_version + 1, "label": label}
        if controller is not None:
            changes["controller"] = controller
        if not (isinstance(prefilter, str) and prefilter == "keep"):
            changes["prefilter"] = prefilter
        return replace(cur, **changes)

    def push(self, state: DesignState) -> DesignState:
        """Make ``state`` current: the redo branch is dropped, the oldest state beyond ``max_depth`` too.

        Raises
        ------
        InputError
            If ``state.version`` is not above every version handed out so far.

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> h = History(DesignState(Shape((Gain(1.0),)), None, 0))
        >>> h.push(h.new_state(controller=Shape((Gain(3.0),)))).controller.gain
        3.0
        """
        if not isinstance(state, DesignState):
            raise InputError(f"History.push: expected a DesignState, got {type(state).__name__}")
        if state.version <= self._last_version:
            raise InputError(f"History.push: version {state.version} is not above the last version "
                             f"{self._last_version} (use History.new_state)")
        del self._states[self._pos + 1:]
        self._states.append(state)
        if len(self._states) > self._max_depth:
            del self._states[: len(self._states) - self._max_depth]
        self._pos = len(self._states) - 1
        self._last_version = state.version
        return state

    def edit(self, *, controller: Shape | None = None, prefilter: Shape | None | str = "keep",
             label: str = "") -> DesignState:
        """Push the current state with these changes; no change: nothing is pushed, the current state returned.

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> h = History(DesignState(Shape((Gain(1.0),)), None, 0))
        >>> h.edit(controller=Shape((Gain(1.0),))).version, len(h)
        (0, 1)
        """
        state = self.new_state(controller=controller, prefilter=prefilter, label=label)
        if state.same_design(self.current):
            return self.current
        return self.push(state)

    def undo(self) -> DesignState:
        """Go back one state and return it.

        Raises
        ------
        InputError
            Nothing to undo (see :attr:`can_undo`).

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> h = History(DesignState(Shape((Gain(1.0),)), None, 0))
        >>> _ = h.edit(controller=Shape((Gain(2.0),)))
        >>> h.undo().controller.gain
        1.0
        """
        if not self.can_undo:
            raise InputError("nothing to undo")
        self._pos -= 1
        return self.current

    def redo(self) -> DesignState:
        """Go forward one state and return it.

        Raises
        ------
        InputError
            Nothing to redo (see :attr:`can_redo`).

        Examples
        --------
        >>> from qftopt.studio.elements import Gain, Shape
        >>> h = History(DesignState(Shape((Gain(1.0),)), None, 0))
        >>> _ = h.edit(controller=Shape((Gain(2.0),)))
        >>> _ = h.undo()
        >>> h.redo().controller.gain
        2.0
        """
        if not self.can_redo:
            raise InputError("nothing to redo")
        self._pos += 1
        return self.current
