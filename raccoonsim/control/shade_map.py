"""``shade_map``: a policy that learns a map of the wire's light by time of day and plans on it
(see :class:`ShadeMap` and ``docs/policies.md``)."""

from __future__ import annotations

import math

import numpy as np

from ..schema.scenario import Policy as PolicyParams
from .planning import Plan, interp_cols, plan_day
from .protocol import Clock, Measure, Move, PolicyBase, PolicyGen, State, Wait
from .sts import PaperSTS


def clear_sky_ghi_w_m2(elevation_deg):
    """Haurwitz's clear-sky global horizontal irradiance [W/m2] for a solar elevation [deg].

    GHI = 1098 cos(z) exp(-0.059 / cos(z)), z the zenith angle, 0 with the sun below the
    horizon (Haurwitz 1945; the form pvlib.clearsky.haurwitz implements). Written out here
    because pvlib's function takes a pandas Series (about 1 ms a call) and the policy calls it
    for one number at a time; a test pins it to pvlib's.
    """
    cos_zenith = np.sin(np.radians(np.asarray(elevation_deg, dtype=float)))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ghi = 1098.0 * cos_zenith * np.exp(-0.059 / cos_zenith)
    return np.where(cos_zenith > 0.0, ghi, 0.0)


def clear_sky_divisor(ghi_w_m2, floor_w_m2: float):
    """What shade_map divides a reading by to map it, and multiplies a prediction by: the
    clear-sky GHI floored at ``floor_w_m2`` (below it a reading's ratio is mostly noise), 0 with
    the sun down (nothing is mapped then, and 0 is predicted)."""
    ghi = np.asarray(ghi_w_m2, dtype=float)
    return np.where(ghi > 0.0, np.maximum(ghi, floor_w_m2), 0.0)


def predict_map(ratio_map: np.ndarray, time_of_day_s: np.ndarray, row_s: float) -> np.ndarray:
    """The learnt map as a field: rows every ``row_s`` over a day, a column per plan position.

    Per position, the prediction at a row's midpoint is the linear interpolation in time of day
    between the position's readings, held flat before the first and after the last; 0 for a
    position never read.

    Parameters
    ----------
    ratio_map : numpy.ndarray
        (n_slots, n_positions): the latest value in time-of-day slot k at position g, NaN where
        none (shade_map keeps readings over the clear-sky GHI [W per W/m2]).
    time_of_day_s : numpy.ndarray
        (n_slots, n_positions): the time of day [s] each value was taken.
    row_s : float
        The rows' spacing [s].

    Returns
    -------
    numpy.ndarray
        (n_rows, n_positions), in the values' unit.
    """
    n_rows = max(1, math.ceil(86400.0 / row_s - 1e-9))
    t = (np.arange(n_rows) + 0.5) * row_s
    out = np.zeros((n_rows, ratio_map.shape[1]))
    for g in range(ratio_map.shape[1]):
        k = np.flatnonzero(~np.isnan(ratio_map[:, g]))
        if k.size:
            out[:, g] = np.interp(t, time_of_day_s[k, g], ratio_map[k, g])
    return out


class ShadeMap(PolicyBase):
    """Learns power versus position and the sun's place in its daily path from its own readings,
    plans the day on that map as the oracle plans on the truth, and replans when a reading misses.

    **The map.** The wire's plan positions (every ``sweep_step_m``, as ``periodic_sweep`` reads
    it) by the time of day in slots of ``map_slot_s``: the time since the run's start modulo a
    day, i.e. the sun's hour angle, which fixes its place along the day's path; the path itself
    moves slowly with the season (declination: < 0.5 deg a day), which the map follows by letting
    the latest reading in a cell replace older ones rather than by modelling it. A reading
    counts at a plan position if the robot stands within a quarter spacing of it. A cell holds
    the reading over Haurwitz's clear-sky GHI at the sun's computed elevation then
    (:func:`clear_sky_ghi_w_m2`, floored at ``GHI_FLOOR_W_M2``; the panel lies flat): the light
    the crowns let through, which the season changes far less than the power at a time of day
    (the morning sun climbs a few minutes earlier or later each day, and the power under it with
    it). The map's prediction for a cell is that ratio, linearly interpolated over the day
    between the position's readings (:func:`predict_map`), times the clear-sky GHI at the time
    predicted for.

    **Exploring** (while fewer than ``map_known_fraction`` of the positions hold a reading from an
    earlier day within ``map_reach_s`` of this time of day and none of those readings came within
    ``map_hold_fraction`` of the clear-sky ceiling (:meth:`sunny_known`: nowhere can read much more
    than such a spot), which is the case all of the first sunny day): walk the wire end to end and
    back, reading at every plan position; where a reading is within ``map_hold_fraction`` of the
    clear-sky ceiling the robot holds, re-reading every slot, as long as it stays there, for at most
    ``map_hold_slots`` slots in one sunny patch (moves along it included), then walks on through it
    (:meth:`_explore_step`): a sunny spot found is used, and the hold is short enough (30 min by
    default, within ``map_reach_s``) that the walk's readings still cover every time of day. The
    ceiling is the highest reading so far relative to Haurwitz's clear-sky irradiance
    (:func:`clear_sky_ghi_w_m2`) at the sun's computed elevation, times that irradiance now.

    **Exploiting** (the map covers the coming hours): plan the rest of the day with
    :func:`plan_day`, the oracle's dynamic programme, on the map's prediction instead of the true
    field, with the robot's own move costs (the :class:`Clock`'s ``move_cost``); execute it, reading
    at every plan position a move passes (:meth:`_walk_to`), at every move's end and every
    ``map_slot_s`` while holding, each reading joining the map. A reading below the prediction by
    more than ``drop_fraction`` of it (and by at least ``power_threshold_w``: a smaller miss is
    sensor noise in deep shade, not worth a search) first reads the two neighbouring plan positions
    (:meth:`_probe`: the shade may have moved a step since the map's reading) and, if the reading
    where that leaves it still misses, falls back to the paper's search
    (:meth:`raccoonsim.control.sts.PaperSTS.search`, the re-initialised step; its readings join the map);
    after it, and after a reading above the prediction by as much, replan. While it holds, a sunlit
    reading whose ratio to the ceiling has fallen ``map_probe_drop`` below the best since its last
    move (the fleck moving on, which a stale map may not know) reads the neighbouring plan positions
    (:meth:`_probe`), the one the map predicts better first, stays at the first that reads more, and
    replans.

    **Sleeping.** A reading at or below ``power_threshold_w`` while even the clear-sky ceiling is
    below four times that (night) sleeps ``check_period_s``, unless the computed sun is up and the
    map covers this time of day (dawn: it plans, and may move to where the first light fell on
    earlier days); a reading as low in the shade of a sunny day does not. The ceiling's ratio is
    learnt only from sunlit readings (above four times ``power_threshold_w``); before the first, the
    ceiling counts as unknown while the computed sun is up, so the first morning is explored, not
    slept through.

    It reads only its own readings, its clock, the computed sun and its motor model, never
    the field. What it does not do: tell a cloud from a crown (a cloudy day's readings lower
    the cells they fall in until sunny readings replace them, and trigger searches and
    replans), or foresee the battery (like the oracle).
    """

    needs_clock = True
    ROW_S = 60.0  # the predicted field's time step [s] for the plan (the oracle's field is per grid step)
    GHI_FLOOR_W_M2 = 20.0  # the divisor's floor (sun ~3 deg up): below it a reading's ratio is mostly noise

    def __init__(self, params: PolicyParams, length_m: float, start_m: float, clock: Clock):
        super().__init__(params, length_m, start_m)
        self.clock = clock
        self.searcher = PaperSTS(params, length_m, start_m)
        self.searcher.step_m = params.reinit_step_m
        n = max(1, math.ceil(self.length_m / params.sweep_step_m - 1e-9))
        self.grid_m = np.linspace(0.0, self.length_m, n + 1)
        self.spacing_m = float(self.grid_m[1] - self.grid_m[0])
        self.slot_s = float(params.map_slot_s)
        self.n_slots = max(1, math.ceil(86400.0 / self.slot_s - 1e-9))
        # the latest reading per cell over the clear-sky GHI then [W per W/m2]
        self.ratio_map = np.full((self.n_slots, self.grid_m.size), np.nan)
        self.time_of_day_s = np.zeros(self.ratio_map.shape)  # its time of day [s]
        self.day_of_reading = np.full(self.ratio_map.shape, -1, dtype=int)  # the day of each cell's reading
        self.sunny = np.zeros(self.ratio_map.shape, dtype=bool)  # whether that reading came near the clear-sky ceiling
        self.ratio = 0.0  # highest reading / clear-sky GHI so far [W per W/m2]
        self.direction = 1 if self.position_m < self.length_m / 2.0 else -1
        self._costs: dict[tuple[float, float], tuple[float, float]] = {}
        self._rows, self._rows_day = np.zeros(0), math.nan
        self.plans = 0
        self.fallbacks = 0
        self.explore_readings = 0

    # -- the map -------------------------------------------------------------------------
    def _slot(self, t_s: float) -> int:
        """The time-of-day slot of ``t_s``."""
        return int((t_s % 86400.0) // self.slot_s) % self.n_slots

    def _cell_index(self, x_m: float) -> int | None:
        """The plan position within a quarter spacing of ``x_m``, or None."""
        g = int(round(x_m / self.spacing_m))
        g = min(max(g, 0), self.grid_m.size - 1)
        return g if abs(x_m - self.grid_m[g]) <= 0.25 * self.spacing_m + 1e-9 else None

    def learn(self, x_m: float, p_w: float) -> None:
        """Enter the reading ``p_w`` [W] taken now at ``x_m`` [m] in the map, and in the ceiling's ratio."""
        now = self.clock.now_s()
        g = self._cell_index(x_m)
        k = self._slot(now)
        ghi = float(clear_sky_ghi_w_m2(self.clock.sun_deg(now)[1]))
        divisor = float(clear_sky_divisor(ghi, self.GHI_FLOOR_W_M2))
        if g is not None and divisor > 0.0:  # with the sun down the prediction is 0 whatever the map says
            self.ratio_map[k, g] = p_w / divisor
            self.day_of_reading[k, g] = int(now // 86400.0)
            self.time_of_day_s[k, g] = now % 86400.0
        if ghi > 50.0 and p_w > 4.0 * self.p.power_threshold_w:  # a sunlit reading, the sun well up
            self.ratio = max(self.ratio, p_w / ghi)
        if g is not None:  # near the ceiling (ceiling_w's, from the GHI just computed); unknown: not
            ceiling = self.ratio * ghi
            self.sunny[k, g] = ceiling > 0.0 and p_w >= self.p.map_hold_fraction * ceiling

    def _earlier(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The time-of-day slots within map_reach_s of t_s (either side), and which of their cells
        hold a reading from an earlier day than t_s's."""
        k = max(1, math.ceil(self.p.map_reach_s / self.slot_s))
        rows = (self._slot(t_s) + np.arange(-k, k + 1)) % self.n_slots
        days = self.day_of_reading[rows]
        return rows, (days >= 0) & (days < int(t_s // 86400.0))

    def known_fraction(self, t_s: float) -> float:
        """Fraction of plan positions holding a reading from an earlier day within map_reach_s of
        this time of day (either side)."""
        return float(self._earlier(t_s)[1].any(axis=0).mean())

    def sunny_known(self, t_s: float) -> bool:
        """Whether an earlier day's reading within map_reach_s of this time of day, anywhere on the
        wire, came within map_hold_fraction of the clear-sky ceiling: no position can read much
        more, so the map is good enough to plan on however few positions it covers."""
        rows, earlier = self._earlier(t_s)
        return bool((self.sunny[rows] & earlier).any())

    def ceiling_w(self, t_s: float) -> float:
        """The clear-sky ceiling [W]: the best reading's ratio to Haurwitz's GHI, times that GHI
        now. Before any reading with the sun up (ratio 0) it is unknown: infinite while the
        computed sun gives more than 100 W/m2 (about 6 deg up), so the first morning in deep
        shade is explored rather than slept through."""
        ghi = float(clear_sky_ghi_w_m2(self.clock.sun_deg(t_s)[1]))
        if self.ratio == 0.0:
            return math.inf if ghi > 100.0 else 0.0
        return self.ratio * ghi

    def _clear_sky_rows(self, origin_s: float) -> np.ndarray:
        """The divisor the map's readings were taken with (:func:`clear_sky_divisor`) at the
        midpoint of each ROW_S row of the day starting at origin_s; kept for the day."""
        if self._rows_day != origin_s:
            t = origin_s + (np.arange(math.ceil(86400.0 / self.ROW_S - 1e-9)) + 0.5) * self.ROW_S
            ghi = clear_sky_ghi_w_m2(np.array([self.clock.sun_deg(float(u))[1] for u in t]))
            self._rows = clear_sky_divisor(ghi, self.GHI_FLOOR_W_M2)
            self._rows_day = origin_s
        return self._rows

    def _cost(self, x0: float, x1: float) -> tuple[float, float]:
        """The Clock's move cost from ``x0`` to ``x1``, memoised."""
        key = (x0, x1)
        if key not in self._costs:
            if self.clock.move_cost is None:
                raise ValueError("shade_map needs the Clock's move_cost to plan")
            self._costs[key] = self.clock.move_cost(x0, x1)
        return self._costs[key]

    def plan_rest_of_day(self) -> tuple[Plan, float, np.ndarray]:
        """Plan from now to the day's end on the map's prediction: (the plan, the day's start [s],
        the predicted field [W], rows every ROW_S by plan positions)."""
        now = self.clock.now_s()
        origin = now - (now % 86400.0)
        prediction = (predict_map(self.ratio_map, self.time_of_day_s, self.ROW_S)
                      * self._clear_sky_rows(origin)[:, None])
        plan = plan_day(prediction, self.ROW_S, self.spacing_m, now - origin, 86400.0, self.position_m, self.grid_m,
                        self.p.oracle_epoch_s, self._cost)
        self.plans += 1
        return plan, origin, prediction

    def expected_w(self, prediction: np.ndarray, t_s: float, x_m: float) -> float:
        """The predicted power [W] at ``t_s`` and ``x_m`` (interpolated between plan positions)."""
        row = min(int((t_s % 86400.0) // self.ROW_S), prediction.shape[0] - 1)
        return float(interp_cols(prediction, self.spacing_m, np.array([row]), np.array([x_m]))[0])

    # -- the sub-policies ------------------------------------------------------------------
    def _delegate(self, gen):
        """Run a sub-policy's generator as ours, learning from each of its readings."""
        reply = None
        while True:
            try:
                cmd = gen.send(reply)
            except StopIteration:
                return
            reply = yield cmd
            if isinstance(cmd, Move):
                self.position_m = float(reply)
            elif isinstance(cmd, Measure) and reply is not None:
                self.learn(self.position_m, float(reply))

    def _explore_step(self, p_w: float, ceiling_w: float, held: int):
        """One step of the walk: hold a slot at a near-ceiling reading, else walk on to the next
        plan position (reversing at the ends). ``held`` counts the slots held in the sunny patch
        the walk is in, moves along it included: after ``map_hold_slots`` of them it walks on
        through the patch without holding, and holds again only in the next patch, after a
        reading below the hold level, or on its way back from an end of the wire, so that a
        slowly moving patch does not keep the walk from the rest of the wire for hours.
        ``ceiling_w``: the clear-sky ceiling now. Returns the new count."""
        sunny = p_w >= self.p.map_hold_fraction * ceiling_w
        if not sunny:
            held = 0  # out of the patch
        if held < self.p.map_hold_slots and sunny:
            self.state = State.HOLD
            self._record("explore_hold", p_w)
            yield Wait(self.slot_s)
            return held + 1
        g = self._cell_index(self.position_m)
        here = round(self.position_m / self.spacing_m) if g is None else g
        onward = here + self.direction
        if not 0 <= onward < self.grid_m.size:
            self.direction = -self.direction
            onward = here + self.direction
            held = 0  # a new pass: the patch at the end may be held again on the way back
        self.state = State.SWEEP
        self._record("explore", p_w)
        yield from self._move(float(self.grid_m[onward]))
        yield Wait(self.p.wait_s)
        return held

    def _walk_to(self, target_m: float):
        """Move to ``target_m`` a plan position at a time, reading (after ``wait_s``, for the
        tracker) at each one passed on the way, each reading joining the map: a move costs the
        same energy per metre in one go or in steps (the motor model's start-up is ~0.1 s), so
        the way's readings come almost free. A reading that fails is skipped, not retried; a
        move that stops short ends the walk."""
        target_m = float(target_m)
        here = self.position_m / self.spacing_m  # in plan spacings
        last = round(target_m / self.spacing_m)
        step = 1 if last > here else -1
        # the plan positions between, the first more than a quarter spacing on (the map's own tolerance)
        first = math.floor(here + 0.25 + 1e-9) + 1 if step > 0 else math.ceil(here - 0.25 - 1e-9) - 1
        for g in range(first, last, step):
            x = float(self.grid_m[g])
            reached = yield from self._move(x)
            if abs(reached - x) > 1e-6:
                return reached
            yield Wait(self.p.wait_s)
            reading = yield Measure()
            if reading is not None:
                self.last_measured_w = float(reading)
                self.learn(self.position_m, float(reading))
        return (yield from self._move(target_m))

    def _probe(self, p_here: float, prediction: np.ndarray):
        """Read the neighbouring plan positions, the one the map predicts better first, and stay at
        the first that reads more than here; back home if neither does. Returns (moved, the
        reading where it stands)."""
        g = self._cell_index(self.position_m)
        if g is None:
            return False, p_here
        now = self.clock.now_s()
        sides = [h for h in (g - 1, g + 1) if 0 <= h < self.grid_m.size]
        sides.sort(key=lambda h: -self.expected_w(prediction, now, float(self.grid_m[h])))
        home = float(self.grid_m[g])
        for h in sides:
            self.state = State.SEARCH
            self._record("probe", p_here)
            yield from self._move(float(self.grid_m[h]))
            yield Wait(self.p.wait_s)
            reading = yield from self._measure()
            self.learn(self.position_m, reading)
            if reading > p_here:
                return True, reading
        yield from self._move(home)
        yield Wait(self.p.wait_s)
        return False, p_here

    def run(self) -> PolicyGen:
        """Read, learn, then sleep, explore or follow the plan (see the class docstring)."""
        best_share = 0.0  # the best share (reading / ceiling) since the last move
        plan, origin, prediction, moves = None, 0.0, None, []
        held = 0
        while True:
            p = yield from self._measure()
            now = self.clock.now_s()
            expected = (None if prediction is None or now >= origin + 86400.0
                        else self.expected_w(prediction, now, self.position_m))
            self.learn(self.position_m, p)
            ceiling = self.ceiling_w(now)
            # with the computed sun up (a ceiling above 0) and a map of this time of day, plan rather
            # than sleep: the map may know a spot where the first light falls before the ceiling rises
            mapped = (0.0 < ceiling < math.inf
                      and (self.known_fraction(now) >= self.p.map_known_fraction or self.sunny_known(now)))
            if p <= self.p.power_threshold_w and ceiling <= 4.0 * self.p.power_threshold_w and not mapped:
                self.state = State.SLEEP  # no sun around: not even the open sky would give much
                self._record("sleep", p)
                plan, prediction = None, None
                yield Wait(self.p.check_period_s)
                continue
            if self.known_fraction(now) < self.p.map_known_fraction and not self.sunny_known(now):
                plan, prediction = None, None
                self.explore_readings += 1
                held = yield from self._explore_step(p, ceiling, held)
                continue
            if plan is not None and expected is not None:
                tolerance = max(self.p.drop_fraction * expected, self.p.power_threshold_w)  # below the sleep
                if p < expected - tolerance:  # threshold a miss is sensor noise, not worth a search
                    self._record("map_missed", p)
                    best_share = 0.0  # it moves: the best since arriving starts again
                    _, p = yield from self._probe(p, prediction)  # the shade moved a step, or the map is wrong here?
                    if p < expected - tolerance:
                        self.fallbacks += 1
                        self.searcher.position_m, self.searcher.events = self.position_m, self.events
                        self.searcher.step_m = self.p.reinit_step_m
                        self.state = State.SEARCH
                        yield from self._delegate(self.searcher.search(p))
                    plan = None
                elif p > expected + tolerance:
                    self._record("map_exceeded", p)
                    plan = None
            # a sunny reading falling behind the best since arriving (relative to the ceiling, so the
            # sun's own decline does not count): the fleck may have moved on; read the neighbours
            share = p / ceiling if 0.0 < ceiling < math.inf else 0.0
            due = bool(moves) and origin + moves[0][0] <= now + self.slot_s
            if (self.p.map_probe_drop > 0.0 and plan is not None and expected is not None and not due
                    and p > 4.0 * self.p.power_threshold_w and share < (1.0 - self.p.map_probe_drop) * best_share):
                moved, p = yield from self._probe(p, prediction)
                share = p / ceiling
                best_share = 0.0
                if moved:
                    plan = None  # the map has changed where the plan stood
            best_share = max(best_share, share)
            if plan is None or now >= origin + 86400.0:
                plan, origin, prediction = self.plan_rest_of_day()
                moves = list(plan.moves)
                self.state = State.HOLD
                self.g_best_w = plan.value_j / 3600.0  # the planned rest of the day [Wh]
                self._record("plan", p)
            now = self.clock.now_s()
            if moves and origin + moves[0][0] <= now + 1e-6:
                _, target = moves.pop(0)
                self.state = State.MOVE
                self.x_best_m = target
                self._record("map_move", p)
                best_share = 0.0
                yield from self._walk_to(target)
                yield Wait(self.p.wait_s)
                continue
            self.state = State.HOLD
            wake_s = now + self.slot_s - (now % self.slot_s) if now % self.slot_s > 1e-6 else now + self.slot_s
            if moves:
                wake_s = min(wake_s, origin + moves[0][0])
            yield Wait(max(wake_s - now, self.p.wait_s))
