"""The planner's strategy as data: the settings, and the ordered list of attempts a plan makes.

A plan runs its attempts in turn (:func:`fsto.planner.pipeline.Planner.plan`). Each attempt makes
a warm start for Stage 2 (from a rough path of Stage 1, the straight line, or a given guess) and
runs Stage 2's chain of solves on it, then the verifier. Later attempts run only while the plan
has not succeeded, and only when their :class:`When` holds; a budget stops the list early. The
list, in order, with the reason for each:

1. ``warm start`` (only with ``Planner.plan(warm_start=...)``): the given guess, the first solver
   alone from a small barrier. Ends the plan when it verifies, or proves the problem infeasible.
2. ``search`` (or ``straight line`` with ``init="straight"``, the paper's competitor, after which
   nothing else runs): the rough path of Stage 1, with the paper's point test when the swept
   search finds none (``SearchSettings.point_fallback``): the swept occupancy closes gaps the
   vehicle can pass, and the rough path is only a warm start. On a scene with static geometry
   the searches use ``static_moves`` (the eight neighbours and waiting) instead of
   ``search.moves``, which step 4 then tries: among shelves the forward fan's path often leads
   Stage 2 into a retry.
3. ``wait N s`` for each of ``retry_waits`` longer than the wait already tried: a vehicle at rest
   lags a path that leaves early, and the warm start then threads a gap it cannot reach in time.
4. ``moves omni`` for each of ``retry_moves``, also when Stage 1 found no path: forward moves
   never turn back or step aside in place, so they may find no way past obstacles that come at the
   vehicle, and a warm start that cannot may lead Stage 2 into an obstacle it cannot leave.
5. ``N elements`` for each of ``retry_elements`` (plans without a budget only: their solvers have
   no iteration caps for deadlines): shorter elements need less room between the nodes. On a
   scene whose elements are longer than ``COARSE_ELEMENT_S`` this comes right after step 2: there
   the vehicle covers more than its own size between two nodes, the room the rows keep between
   them is what fails most plans, and neither a wait nor another move set gives it back.
6. ``hold`` and ``hold on N elements`` (``retry_hold``; also from a start Stage 1 calls blocked):
   the rough path holds at the start through the first obstacle that reaches the vehicle there,
   and Stage 2 may back off or edge aside, which no grid path expresses at a start on the map's
   edge. From a blocked start such a plan stands only where it verifies.
7. ``fallback solvers`` (``OcpSettings.fallback``, scenes without static geometry), while the
   plan has not verified and some attempt's solves did not converge: each fallback solver in turn
   from the first search's rough path. They take far longer than the retries above (a CasADi
   build takes from a third of a second to seconds, a solve up to a second at 200 obstacles) and
   hold their memory once built, and the retries plan nearly every case they would.
8. ``straight line`` (``retry_straight``), while no search so far found a rough path: Stage 1's
   conservative occupancy may block every way the vehicle can still take (fleeing down an aisle
   ahead of an oncoming mover), and Stage 2 from the straight line may find it; the verifier
   decides. This plan stands only where it verifies; else the plan reports the failed search.

Within each attempt Stage 2 tries its solves in turn until one converges: in steps 1 to 6 the
first solver and the Riccati solver's restart from a larger barrier, in step 7 the fallback
solvers, in step 8 all of :meth:`fsto.OcpSettings.attempts`. On a scene with static geometry the
CasADi fallbacks are left out (:meth:`Attempt.solves_for`): there they hold only the nearest
pieces, take seconds to build and to solve, and fatrop may not return, while the retries above
plan such cases (``docs/benchmarks.md``). ``docs/benchmarks.md`` gives what each step buys on the
Table II cases.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Literal

from fsto.errors import LARGEST, InvalidInputError, is_count, is_number, shown
from fsto.ocp import MAX_ELEMENTS, OcpSettings
from fsto.rough import MOVE_SETS, Moves, SearchSettings

Init = Literal["search", "straight"]

# Elements longer than this (s) make the finer elements the first retry (step 5 of the list): on
# such elements the room the rows keep between the nodes is what fails a first attempt, where on
# shorter ones a wait or the hold verifies the plan and finer elements first would only add a
# failed attempt (docs/benchmarks.md, growth, gives the measurements).
COARSE_ELEMENT_S = 1.0


class When(str, Enum):
    """When an attempt runs."""

    #: Only with a warm start given, before every other attempt.
    WARM = "warm"
    #: As the plan's first attempt without a warm start (or after a warm start that fell short).
    FIRST = "first"
    #: While the plan so far failed in Stage 2 (nlp_failed or verification_failed).
    STAGE2_FAILED = "stage2_failed"
    #: While the plan so far failed in Stage 2 and some attempt's solves did not converge (nlp_failed).
    STAGE2_UNCONVERGED = "stage2_unconverged"
    #: While the plan so far failed in Stage 2, or Stage 1 found no path (from a start it left).
    STAGE2_FAILED_OR_NO_PATH = "stage2_failed_or_no_path"
    #: While the plan so far failed in Stage 2, or Stage 1 called the start blocked.
    STAGE2_FAILED_OR_BLOCKED = "stage2_failed_or_blocked"
    #: While no search so far found a rough path.
    SEARCH_FAILED = "search_failed"


class Rough(str, Enum):
    """Where an attempt's warm start for Stage 2 comes from."""

    SEARCH = "search"
    STRAIGHT = "straight"
    GIVEN = "given"


@dataclass(frozen=True)
class Attempt:
    """One way of planning: its ``label`` (as reports name it), when it runs, where its warm
    start comes from (``searches``, tried in turn until one finds a path, for a rough path of
    Stage 1), the Stage 2 chain ``solves`` (tried in turn until one converges), and its
    conditions: ``wait_s``, a start wait that must be longer than any tried before; ``hold``, the
    rough path holds at the start through an obstacle there (only where one reaches it, or the
    start is blocked); ``unbudgeted``, skipped under a budget."""

    label: str
    when: When
    rough: Rough
    solves: tuple[OcpSettings, ...]
    searches: tuple[SearchSettings, ...] = ()
    wait_s: float | None = None
    hold: bool = False
    unbudgeted: bool = False

    @property
    def ocp(self) -> OcpSettings:
        """The discretization every solve of the chain shares: the first's."""
        return self.solves[0]

    def solves_for(self, static: bool) -> tuple[OcpSettings, ...]:
        """The chain on a scene with (``static``) or without static geometry: with it, the Riccati
        solves only (see the module), unless the chain has no Riccati solve at all."""
        if not static:
            return self.solves
        return tuple(solve for solve in self.solves if solve.solver == "riccati") or self.solves


def _check(name: str, ok: bool, message: str) -> None:
    if not ok:
        raise InvalidInputError(f"PlannerSettings.{name}: {message}")


@dataclass(frozen=True)
class PlannerSettings:
    """What a plan tries, and in which order (the module's list says why).

    ``search`` and ``ocp``: Stage 1 and Stage 2. ``init``: "search" (FSTO: Stage 2 warm-started
    from Stage 1's rough path) or "straight" (the paper's competitor: from the straight line from
    start to goal, Stage 1 skipped, no retries). ``retry_waits`` (s): start waits to retry with, each
    tried only when longer than the wait already tried. ``retry_moves``: move sets to retry with
    ("forward", "omni", "toward_goal"). ``retry_elements``: element counts NE to retry Stage 2 on, with the first
    solver alone, from the first rough path (plans without a budget only). ``retry_hold``: last,
    hold at the start through an obstacle that reaches it, on NE and on each of ``retry_elements``.
    ``retry_straight``: last, Stage 2 from the straight line while no search found a rough path.
    ``static_moves``: the searches' move set on a scene with static geometry, ``search.moves``
    then a retry ("omni", the default: walls and shelves stop the paper's forward fan, which never
    turns back or steps aside, and a rough path among them must; None: ``search.moves`` there too).
    ``goal_tolerance`` (m): with a value, a verified plan whose rear axle ends farther than this
    from the goal is ``goal_not_reached`` instead of ``success``; None (the default) keeps the
    paper's relaxed goal, where success means a verified trajectory over t_f, not arrival.
    """

    search: SearchSettings = field(default_factory=SearchSettings)
    ocp: OcpSettings = field(default_factory=OcpSettings)
    init: Init = "search"
    retry_waits: tuple[float, ...] = (2.0, 4.0, 6.0, 8.0)
    retry_moves: tuple[Moves, ...] = ("omni",)
    retry_elements: tuple[int, ...] = (160,)
    retry_hold: bool = True
    retry_straight: bool = True
    static_moves: Moves | None = "omni"
    goal_tolerance: float | None = None

    def __post_init__(self) -> None:
        _check(
            "goal_tolerance",
            self.goal_tolerance is None or (is_number(self.goal_tolerance) and 0 <= self.goal_tolerance <= LARGEST),
            f"must be None or metres from 0 to {LARGEST:g}, got {shown(self.goal_tolerance)}",
        )
        _check("init", self.init in ("search", "straight"), f"must be 'search' or 'straight', got {shown(self.init)}")
        for name in ("retry_hold", "retry_straight"):
            _check(name, isinstance(getattr(self, name), bool), f"must be True or False, got {shown(getattr(self, name))}")
        _check(
            "retry_waits",
            all(is_number(w) and 0 <= w <= LARGEST for w in self.retry_waits),
            f"must be seconds from 0 to {LARGEST:g}, got {shown(self.retry_waits)}",
        )
        _check(
            "retry_moves",
            all(moves in MOVE_SETS for moves in self.retry_moves),
            f"must name move sets ({', '.join(repr(name) for name in MOVE_SETS)}), got {shown(self.retry_moves)}",
        )
        _check(
            "static_moves",
            self.static_moves is None or self.static_moves in MOVE_SETS,
            f"must be None or name a move set ({', '.join(repr(name) for name in MOVE_SETS)}), got {shown(self.static_moves)}",
        )
        _check(
            "retry_elements",
            all(is_count(n, 2) and n <= MAX_ELEMENTS for n in self.retry_elements),
            f"must be element counts from 2 to {MAX_ELEMENTS}, got {shown(self.retry_elements)}",
        )

    @classmethod
    def paper(cls, init: Init = "search") -> PlannerSettings:
        """The pipeline as published: Stage 1 tests the covering circle at the grid nodes' instants
        only (``mode="point"``) with the four forward moves along +x and moves from t = 0, Stage 2
        is :meth:`OcpSettings.paper`, and nothing is retried."""
        return cls(
            search=SearchSettings(mode="point", moves="forward", start_wait=0),
            ocp=OcpSettings.paper(),
            init=init,
            retry_waits=(),
            retry_moves=(),
            retry_elements=(),
            retry_hold=False,
            retry_straight=False,
            static_moves=None,
        )

    def element_retries(self) -> list[OcpSettings]:
        """Stage 2 of the ``retry_elements`` retries: the first solver alone on each other NE."""
        return [replace(self.ocp, elements=n, fallback=()) for n in self.retry_elements if n != self.ocp.elements]

    def solve_settings(self) -> list[OcpSettings]:
        """Every discretization and solver a plan may run Stage 2 with."""
        return [*self.ocp.attempts(), *(solve for ocp in self.element_retries() for solve in ocp.attempts())]

    def strategy(self, warm: bool = False, static: bool = False, coarse: bool = False) -> tuple[Attempt, ...]:
        """The attempts a plan makes, in order (see the module); ``warm``: a warm start is given;
        ``static``: the scene has static geometry, searched with ``static_moves``; ``coarse``: its
        elements are longer than ``COARSE_ELEMENT_S``, and the finer elements are the first retry."""
        chain = self.ocp.attempts()
        attempts = [Attempt("warm start", When.WARM, Rough.GIVEN, chain[:1])] if warm else []
        if self.init == "straight":
            return (*attempts, Attempt("straight line", When.FIRST, Rough.STRAIGHT, chain))
        # The first solver and its restart serve every attempt; the fallback solvers, which take
        # far longer and hold memory once built, serve one attempt of their own and the last.
        first = replace(self.ocp, fallback=()).attempts()
        fallbacks = chain[len(first) :]
        search, retry_moves = self.search, self.retry_moves
        if static and self.static_moves is not None:
            # Among walls the move sets trade places: the scene's first, the usual one a retry.
            search, retry_moves = replace(search, moves=self.static_moves), (search.moves, *retry_moves)
        searches = (search, replace(search, mode="point")) if search.mode == "swept" and search.point_fallback else (search,)
        attempts.append(Attempt("search", When.FIRST, Rough.SEARCH, first, searches))
        failed = When.STAGE2_FAILED
        finer = self.element_retries()
        refined = [Attempt(f"{ocp.elements} elements", failed, Rough.SEARCH, ocp.attempts(), searches, unbudgeted=True) for ocp in finer]
        if coarse:
            attempts += refined
        attempts += [Attempt(f"wait {seconds:g} s", failed, Rough.SEARCH, first, searches, wait_s=seconds) for seconds in self.retry_waits]
        attempts += [
            Attempt(f"moves {moves}", When.STAGE2_FAILED_OR_NO_PATH, Rough.SEARCH, first, tuple(replace(s, moves=moves) for s in searches))
            for moves in dict.fromkeys(retry_moves)
            if moves != search.moves
        ]
        if not coarse:
            attempts += refined
        if self.retry_hold:
            held = tuple(replace(s, check_wait=False) for s in searches)
            blocked = When.STAGE2_FAILED_OR_BLOCKED
            attempts.append(Attempt("hold", blocked, Rough.SEARCH, first, held, hold=True))
            attempts += [
                Attempt(f"hold on {ocp.elements} elements", blocked, Rough.SEARCH, ocp.attempts(), held, hold=True, unbudgeted=True)
                for ocp in finer
            ]
        if fallbacks and not static:
            attempts.append(Attempt("fallback solvers", When.STAGE2_UNCONVERGED, Rough.SEARCH, fallbacks, searches))
        if self.retry_straight:
            attempts.append(Attempt("straight line", When.SEARCH_FAILED, Rough.STRAIGHT, chain))
        return tuple(attempts)
