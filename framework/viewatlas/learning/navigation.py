"""Navigation with the learned knowledge: views in, commands out (no pose, no map).

The :class:`Navigator` is the robot's side of ``viewatlas navigate``. Given a goal (a set of
RVs: a node of T), at every step it

1. localises the current view CV to {CN, CRV} with the frozen learner (TR from CRV and its
   neighbours, then CN, its exits, and a search of the whole atlas when lost);
2. plans with espp from CRV to the goal over the GT-model, and re-plans whenever CRV leaves the
   route;
3. steers along the route by local vision-guided control. The inverse memory estimates the
   command from CV to each of the next ``lookahead`` RVs of the route. An RV whose command is
   negligible, or clearly backward, is where the robot already is or has passed, and the
   route advances past it. The nearest RV that TR says one command reaches is the target,
   and the memory's command is executed; a turn beyond the limit is cut to it with the move
   shortened in proportion. Where TR reaches none of them (a heavy change lies between, so
   the memory matches nothing), the commands recorded on G's edge toward the next RV, its
   control rule, are replayed.

It stops when it believes it is at the goal: CRV is a goal RV, or a goal RV is the next on the
route and the memory's command to it is negligible, or the plan ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from viewatlas.core.contracts import Command, CommandLimits, LoopFilter, Reachability, View
from viewatlas.learning.geography import GTModel
from viewatlas.learning.learner import Learner


@dataclass(frozen=True)
class NavigatorOptions:
    """How the navigator follows a route (the ``[navigation]`` table).

    Attributes:
        lookahead: how many RVs ahead on the route the memory is asked about.
        arrive_fraction: a command whose turn and move are both below this fraction of
            their limits means the robot is already at the RV it aims at.
        stall_steps: after this many steps in a row without moving ahead, the view is
            localised again in the whole atlas and the route planned anew. Replaying the
            commands a route recorded for a turn on the spot (a drive that turned round there)
            is no stall, up to a whole turn.
        localisation_min_matches: the singular points TR must match when localising in the
            whole atlas (a loop closure asks for more; a wrong guess here costs a re-plan).
        slow_turns: a turn cut to the limit shortens the move in proportion, so that the
            robot can regain a route learnt at the turning limit.
    """

    lookahead: int = 4
    arrive_fraction: float = 0.15
    stall_steps: int = 5
    localisation_min_matches: int = 2
    slow_turns: bool = True

    def __post_init__(self) -> None:
        if self.lookahead < 1 or self.stall_steps < 1 or not 0.0 < self.arrive_fraction < 1.0:
            raise ValueError("lookahead and stall_steps must be >= 1 and arrive_fraction in (0, 1)")


class Navigator:
    """Drives toward a goal with views only.

    Args:
        learner: a learner holding the model's atlas; it is frozen here (the model never
            changes while navigating).
        gt: the GT-model over the same atlas.
        limits: the command limits.
        options: how to follow routes.
        filters: the loop filters of the global localisation (default: the learner's). A
            wrong localisation costs only a re-plan here, so fewer filters than for a loop
            closure serve better: ``uniformity`` would refuse every view with few singular
            points.
    """

    def __init__(
        self,
        learner: Learner,
        gt: GTModel,
        limits: CommandLimits,
        options: NavigatorOptions | None = None,
        filters: Sequence[LoopFilter] | None = None,
    ) -> None:
        if gt.atlas is not learner.atlas:
            raise ValueError("the GT-model and the learner must share one atlas")
        learner.freeze()
        self.learner = learner
        self.gt = gt
        self.limits = limits
        self.options = options or NavigatorOptions()
        self.filters = filters
        self.goal: frozenset[int] = frozenset()
        self.plan: tuple[int, ...] = ()
        """The planned RVs, from where the robot was when it planned to a goal RV."""
        self.head = 0
        """The position in :attr:`plan` of the RV the robot is at."""
        self.arrived = False
        self.replans = 0
        self.lost_steps = 0
        self._replay: list[Command] = []  # the rest of the edge commands being replayed
        self._stalled = 0  # steps in a row without moving ahead
        self._spun = 0.0  # the turn on the spot replayed since the robot last moved
        self._replayed = False  # the last command came from a route's recorded commands
        self._replay_edge: tuple[int, ...] = ()

    @property
    def crv(self) -> int | None:
        """The RV the robot believes it is at, or ``None`` when lost."""
        return self.learner.crv

    @property
    def route(self) -> tuple[int, ...]:
        """The rest of the plan, from the RV the robot is at to a goal RV."""
        return self.plan[self.head :]

    @property
    def has_route(self) -> bool:
        """Whether the navigator knows a route from where it believes it is to the goal."""
        return len(self.route) > 1

    def start(self, view: View, goal: frozenset[int]) -> None:
        """Begin a trial: localise ``view`` in the whole atlas and plan to ``goal``.

        Raises:
            ValueError: ``goal`` is empty.
        """
        if not goal:
            raise ValueError("the goal holds no RV")
        self.goal = goal
        self.plan, self.head = (), 0
        self.arrived = False
        self.replans = self.lost_steps = self._stalled = 0
        self._spun, self._replayed = 0.0, False
        self._replay, self._replay_edge = [], ()
        self.learner.relocalise(view, self.filters, self.options.localisation_min_matches)
        self._localised()

    def observe(self, command: Command, view: View) -> None:
        """Take the view read after executing ``command``: localise, and re-plan if needed.

        When the robot has not moved for ``stall_steps`` steps (not counting a turn on the
        spot that a route recorded, up to a whole turn), the localisation is not trusted any
        more: the view is localised again in the whole atlas.
        """
        self.learner.process(command, view)
        stalled = self._stalled >= self.options.stall_steps or self._spun >= 2.0 * math.pi
        if self.learner.crv is None or stalled:
            self.learner.relocalise(view, self.filters, self.options.localisation_min_matches)
            if stalled:
                self.plan, self.head, self._stalled, self._spun = (), 0, 0, 0.0
        self._localised()
        replayed, self._replayed = self._replayed, False
        if abs(command.move) >= 0.05 * self.limits.max_move:
            self._stalled, self._spun = 0, 0.0
        elif replayed:
            self._spun += abs(command.turn)  # the route's own turn on the spot
        else:
            self._stalled += 1

    def next_command(self) -> Command | None:
        """The command to execute now, or ``None`` (arrived, lost, or no route)."""
        self._replayed = False
        code = self.learner.code
        if self.arrived or code is None:
            return None
        memory, atlas = self.learner.memory, self.learner.atlas
        # TR from CV to each RV ahead, asked only when the decision needs it and once a call:
        # the route advancing past an RV shifts the same RVs forward.
        answers: dict[int, Reachability] = {}

        def answer(view: int) -> Reachability:
            if view not in answers:
                answers[view] = memory.reachable(code, atlas.code(view))
            return answers[view]

        while self.has_route:
            ahead = self.route[1 : 1 + self.options.lookahead]
            first = answer(ahead[0])
            if first.command is not None and (
                self._negligible(first.command) or self._behind(first.command)
            ):
                self._reached(ahead[0])  # already there, or past it
                if self.arrived:
                    return None
                continue
            for view in ahead:
                tr = answer(view)
                if tr.reachable and tr.command is not None:
                    self._replay = []
                    return self._within_limits(tr.command)
            return self._follow_edge()
        if self.plan and self.plan[-1] in self.goal:
            self.arrived = True  # the end of the plan, reached without a confirming view
        return None

    # -- inside -----------------------------------------------------------------------

    def _localised(self) -> None:
        """Fit the route to where the learner now puts the robot.

        CRV on the plan sets the route's head there, forward or back: TR keeps CRV up to one
        command behind the robot, and the next command then finds the RV ahead negligible.
        """
        crv = self.learner.crv
        if crv is None:
            self.lost_steps += 1
            return
        if crv in self.goal:
            self.arrived = True
            return
        if crv in self.plan:
            self.head = self.plan.index(crv)
            return
        # CRV is off the plan; an RV of the route may still reach CV (the same place seen on
        # another lap, say): then keep the plan.
        reaching = self._last_reaching(self.route[: 1 + self.options.lookahead])
        if reaching is not None:
            self.head = self.plan.index(reaching)
            return
        # Re-plan from every RV of CN that reaches CV: espp takes the set.
        cn = self.learner.cn
        members = self.learner.atlas.neighbourhood(cn).views if cn is not None else []
        others = [v for v in members if v != crv]
        answer = self.gt.route_views({crv, *self._reaching(others)}, self.goal)
        self.plan = () if answer is None else answer.views
        self.head = 0
        self._replay, self._replay_edge = [], ()
        self.replans += 1

    def _reaching(self, views: Sequence[int]) -> list[int]:
        """The RVs of ``views`` from which TR reaches CV by one command."""
        code = self.learner.code
        if code is None:
            return []
        memory, atlas = self.learner.memory, self.learner.atlas
        return [v for v in views if memory.reachable(atlas.code(v), code).reachable]

    def _last_reaching(self, views: Sequence[int]) -> int | None:
        """The last RV of ``views`` from which TR reaches CV by one command, or ``None``."""
        code = self.learner.code
        if code is None:
            return None
        memory, atlas = self.learner.memory, self.learner.atlas
        for v in reversed(views):
            if memory.reachable(atlas.code(v), code).reachable:
                return v
        return None

    def _advance(self, view: int) -> None:
        """The robot is at ``view`` of the route: the route starts there."""
        self.head = self.plan.index(view, self.head)

    def _reached(self, view: int) -> None:
        """The view shows the robot at ``view`` of the route."""
        self._advance(view)
        if view in self.goal:
            self.arrived = True

    def _follow_edge(self) -> Command | None:
        """Replay the commands recorded on G's edge from the route's first RV to its second,
        one a step; the memory's estimate toward the second when the edge recorded none."""
        edge = self.route[:2]
        if self._replay_edge != edge or not self._replay:
            self._replay_edge = edge
            recorded = self.gt.graph.edges[edge].get("commands", ())
            self._replay = [Command(t, m) for t, m in recorded]
        if not self._replay:
            code = self.learner.code
            assert code is not None
            estimate = self.learner.memory.estimate(code, self.learner.atlas.code(edge[1]))
            return None if estimate is None else self._within_limits(estimate)
        command = self._replay.pop(0)
        self._replayed = True
        if not self._replay:
            self._advance(edge[1])  # the edge's control rule leads there
        return self._within_limits(command)

    def _behind(self, command: Command) -> bool:
        """Whether ``command`` leads back: the RV lies clearly behind the robot."""
        return command.move < -self.options.arrive_fraction * self.limits.max_move

    def _negligible(self, command: Command) -> bool:
        """Whether ``command`` hardly moves the robot: the view is already there."""
        fraction = self.options.arrive_fraction
        return (
            abs(command.turn) < fraction * self.limits.max_turn
            and abs(command.move) < fraction * self.limits.max_move
        )

    def _within_limits(self, command: Command) -> Command:
        """``command`` brought just inside the paper's limits.

        A turn beyond the limit is cut to it, and the move shortened in proportion: turning
        less while moving as far would carry the robot wide of its target, and a route learnt
        at the turning limit could then never be regained.
        """
        turn_limit = self.limits.max_turn * (1.0 - 1e-6)
        move_limit = self.limits.max_move * (1.0 - 1e-6)
        turn, move = command.turn, max(command.move, 0.0)
        if abs(turn) > turn_limit:
            if self.options.slow_turns:
                move *= turn_limit / abs(turn)
            turn = math.copysign(turn_limit, turn)
        return Command(turn, min(move, move_limit))
