"""Stimuli and trial lists for the passive treasure hunt (paper §"Passive Satisficing Task").

Each stimulus has four binary cues X_1..X_4: colour, shape, contour and line orientation. On a trial the
participant sees two different stimuli, exactly one of which is the treasure, and picks one before the
deadline. 240 training trials (with win/lose feedback) are followed by two test datasets of 120 trials
each (no feedback), under the group's time pressure (2 s none, 750 ms moderate, 500 ms intense).

The cue-validity table
----------------------
The paper does not publish its cue validities, so the model is the naive-Bayes one the rest of the
project assumes (``Y -> X_l``): P(treasure) = 1/2 and, for each cue l with validity w_l,

    P(X_l = 1 | treasure) = w_l,     P(X_l = 1 | not treasure) = 1 - w_l,

so that P(treasure | X_l = 1) = w_l for the cue alone and every cue value is shown half of the time.
Over all four cues, P(treasure | x) = σ(Σ_l (2 x_l - 1) logit(w_l)). Default validities are 0.8, 0.7,
0.6, 0.55: a clearly best cue and a nearly useless one, so that dropping the worst cue under time pressure
costs little. An observer who knows the table and uses all four cues picks the treasure on 89 % of the
generated pairs, 88 % with the best two and 81 % with the best one alone.

Trials
------
On each trial the treasure is drawn from P(x | treasure) and the other stimulus from P(x | not treasure),
redrawn until the two differ. Given the pair {a, b}, the chance that a is the treasure is then
σ(LO(a) - LO(b)) with LO the log-odds above: exactly what an observer who knows the table computes. The
treasure is on the left in exactly half of each block's trials (odd blocks: the extra one at random),
in random order. One seeded `numpy.random.Generator` per list.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from sim.passive_log import PassiveTrialRecord

__all__ = [
    "CUE_NAMES",
    "DEFAULT_CUES",
    "TEST_DEADLINES_MS",
    "Cue",
    "CueValidityTable",
    "PassiveDesign",
    "PassiveTrial",
    "all_stimuli",
    "block_sides",
    "draw_trial",
    "generate_trials",
]

CUE_NAMES = ("colour", "shape", "contour", "line_orientation")
# Deadline per time-pressure group in the test phase (paper §Time Pressure).
TEST_DEADLINES_MS = MappingProxyType({"none": 2000, "moderate": 750, "intense": 500})


@dataclass(frozen=True)
class Cue:
    """A binary cue. ``validity`` = P(treasure | this cue shows ``values[1]``), from this cue alone."""

    name: str
    values: tuple[str, str]
    validity: float

    def __post_init__(self) -> None:
        if not (isinstance(self.validity, int | float) and 0 < self.validity < 1):
            raise ValueError(f"cue {self.name!r}: validity must be in (0, 1), got {self.validity!r}")
        if len(self.values) != 2 or self.values[0] == self.values[1]:
            raise ValueError(f"cue {self.name!r}: needs two different values, got {self.values!r}")


DEFAULT_CUES: tuple[Cue, ...] = (
    Cue("colour", ("blue", "orange"), 0.8),
    Cue("shape", ("square", "circle"), 0.7),
    Cue("contour", ("solid", "dashed"), 0.6),
    Cue("line_orientation", ("horizontal", "vertical"), 0.55),
)


def all_stimuli(n_cues: int = 4) -> np.ndarray:
    """All 2^n cue vectors, shape (2^n, n), in binary counting order (cue 0 is the highest bit)."""
    codes = np.arange(1 << n_cues)
    return ((codes[:, None] >> np.arange(n_cues - 1, -1, -1)) & 1).astype(np.int8)


@dataclass(frozen=True)
class CueValidityTable:
    """P(treasure | cues) defined by per-cue validities under naive Bayes (see the module docstring)."""

    cues: tuple[Cue, ...] = DEFAULT_CUES

    def __post_init__(self) -> None:
        if not self.cues:
            raise ValueError("a cue-validity table needs at least one cue")

    @property
    def n_cues(self) -> int:
        return len(self.cues)

    @property
    def validities(self) -> np.ndarray:
        return np.array([c.validity for c in self.cues])

    def _check(self, stimuli) -> np.ndarray:
        x = np.asarray(stimuli)
        if x.shape[-1:] != (self.n_cues,) or not np.isin(x, (0, 1)).all():
            raise ValueError(f"stimuli must be 0/1 vectors of {self.n_cues} cues, got {stimuli!r}")
        return x.astype(float)

    def log_odds(self, stimuli) -> np.ndarray:
        """log P(treasure | x) / P(not treasure | x) = Σ_l (2 x_l - 1) logit(w_l)."""
        w = self.validities
        return (2 * self._check(stimuli) - 1) @ np.log(w / (1 - w))

    def p_treasure(self, stimuli) -> np.ndarray:
        """P(treasure | x) for one stimulus (shape (n,)) or many (shape (m, n))."""
        return 1 / (1 + np.exp(-self.log_odds(stimuli)))

    def p_stimulus(self, treasure: bool) -> np.ndarray:
        """P(x | treasure) or P(x | not treasure) for every stimulus of `all_stimuli`, shape (2^n,)."""
        x = all_stimuli(self.n_cues)
        p1 = self.validities if treasure else 1 - self.validities
        return np.prod(np.where(x == 1, p1, 1 - p1), axis=1)

    def p_first_is_treasure(self, a, b) -> np.ndarray:
        """P(a is the treasure | exactly one of a, b is) = σ(LO(a) - LO(b))."""
        return 1 / (1 + np.exp(-(self.log_odds(a) - self.log_odds(b))))

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """Every stimulus and its P(treasure | x): arrays of shape (2^n, n) and (2^n,)."""
        x = all_stimuli(self.n_cues)
        return x, self.p_treasure(x)


@dataclass(frozen=True)
class PassiveTrial:
    """One trial: two stimuli (0/1 per cue, in the table's cue order) and which one is the treasure."""

    phase: str  # "training" or "test"
    block: int  # 0 for training, 1..n for the test datasets
    trial: int  # index within the block
    left: tuple[int, ...]
    right: tuple[int, ...]
    correct_side: str  # "left" or "right"
    p_left_treasure: float  # σ(LO(left) - LO(right))
    deadline_ms: int
    feedback: bool  # win / lose shown after the response (training only)

    def record(
        self,
        trial_id: str,
        response: str | None,
        rt_ms: float | None,
        timed_out: bool,
        *,
        phase: str | None = None,
        block: int | None = None,
        feedback: bool | None = None,
        interrupted: bool = False,
    ) -> PassiveTrialRecord:
        """This trial and its answer as a row of the passive log (`sim.passive_log`); phase, block and
        feedback default to the trial's own (a study protocol may number blocks across its steps)."""
        return PassiveTrialRecord(
            id=trial_id,
            phase=self.phase if phase is None else phase,
            block=self.block if block is None else block,
            trial=self.trial,
            left_cues=self.left,
            right_cues=self.right,
            correct_side=self.correct_side,
            response=response,
            rt_ms=rt_ms,
            deadline_ms=self.deadline_ms,
            timed_out=timed_out,
            feedback=self.feedback if feedback is None else feedback,
            interrupted=interrupted,
        )


@dataclass(frozen=True)
class PassiveDesign:
    """Trial counts and deadlines. `for_condition` sets the test deadline of a time-pressure group."""

    n_training: int = 240
    n_test_blocks: int = 2
    n_test: int = 120
    training_deadline_ms: int = 2000
    test_deadline_ms: int = 750
    table: CueValidityTable = field(default_factory=CueValidityTable)

    def __post_init__(self) -> None:
        for name in ("n_training", "n_test_blocks", "n_test", "training_deadline_ms", "test_deadline_ms"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                raise ValueError(f"{name} must be a non-negative int, got {value!r}")
        if self.training_deadline_ms == 0 or self.test_deadline_ms == 0:
            raise ValueError("deadlines must be positive (in ms)")

    @classmethod
    def for_condition(cls, condition: str, **kwargs) -> PassiveDesign:
        if condition not in TEST_DEADLINES_MS:
            raise ValueError(
                f"unknown time-pressure condition {condition!r}; choose from {list(TEST_DEADLINES_MS)!r}"
            )
        return cls(test_deadline_ms=TEST_DEADLINES_MS[condition], **kwargs)


def _draw_pairs(table: CueValidityTable, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n (treasure, other) pairs: treasure ~ P(x | T), other ~ P(x | not T), redrawn until they differ."""
    w = table.validities
    treasure = np.empty((n, table.n_cues), dtype=np.int8)
    other = np.empty_like(treasure)
    todo = np.arange(n)
    while todo.size:
        t = (rng.random((todo.size, table.n_cues)) < w).astype(np.int8)
        o = (rng.random((todo.size, table.n_cues)) < 1 - w).astype(np.int8)
        treasure[todo], other[todo] = t, o
        todo = todo[np.all(t == o, axis=1)]
    return treasure, other


def block_sides(n: int, rng: np.random.Generator) -> np.ndarray:
    """Whether the treasure is on the left, for each of a block's n trials: exactly half of them (odd n:
    the extra one at random), in random order. A trial's side is its design cell."""
    left_is_treasure = np.zeros(n, dtype=bool)
    left_is_treasure[: n // 2] = True
    if n % 2:
        left_is_treasure[-1] = rng.random() < 0.5
    rng.shuffle(left_is_treasure)
    return left_is_treasure


def draw_trial(
    table: CueValidityTable,
    *,
    phase: str,
    block: int,
    trial: int,
    left_is_treasure: bool,
    deadline_ms: int,
    feedback: bool,
    rng: np.random.Generator,
) -> PassiveTrial:
    """One trial of a given design cell (the treasure's side): a fresh (treasure, other) pair from `rng`.
    The study runner draws each trial from a generator of its own, and a repeat of an interrupted trial
    from the same one (the same pair: a reload adds no evidence)."""
    treasure, other = _draw_pairs(table, 1, rng)
    left, right = (treasure[0], other[0]) if left_is_treasure else (other[0], treasure[0])
    return PassiveTrial(
        phase=phase,
        block=block,
        trial=trial,
        left=tuple(int(v) for v in left),
        right=tuple(int(v) for v in right),
        correct_side="left" if left_is_treasure else "right",
        p_left_treasure=float(table.p_first_is_treasure(left, right)),
        deadline_ms=deadline_ms,
        feedback=feedback,
    )


def _block(
    design: PassiveDesign, phase: str, block: int, n: int, deadline_ms: int, rng: np.random.Generator
) -> list[PassiveTrial]:
    table = design.table
    treasure, other = _draw_pairs(table, n, rng)
    left_is_treasure = block_sides(n, rng)
    left = np.where(left_is_treasure[:, None], treasure, other)
    right = np.where(left_is_treasure[:, None], other, treasure)
    p_left = table.p_first_is_treasure(left, right)
    return [
        PassiveTrial(
            phase=phase,
            block=block,
            trial=i,
            left=tuple(int(v) for v in left[i]),
            right=tuple(int(v) for v in right[i]),
            correct_side="left" if left_is_treasure[i] else "right",
            p_left_treasure=float(p_left[i]),
            deadline_ms=deadline_ms,
            feedback=phase == "training",
        )
        for i in range(n)
    ]


def generate_trials(design: PassiveDesign | None = None, *, seed: int) -> tuple[PassiveTrial, ...]:
    """The trial list of one participant: training block 0, then test blocks 1..n_test_blocks."""
    design = PassiveDesign() if design is None else design
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng(seed)
    trials = _block(design, "training", 0, design.n_training, design.training_deadline_ms, rng)
    for b in range(1, design.n_test_blocks + 1):
        trials += _block(design, "test", b, design.n_test, design.test_deadline_ms, rng)
    return tuple(trials)
