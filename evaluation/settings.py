"""Every setting of the paper's experiments, in one place.

The paper gives no sample count, stiffness values, force profile, gains or
repeat counts; the values chosen here are the package's, and
:func:`dataclasses.asdict` of the :class:`Settings` in use is written to the
JSON record of every ``spd-eval`` run.

The demonstration is :func:`spd_envs.demos.rotating_stiffness` with its own
documented defaults (the stiffness ellipse rotating by 90 degrees, recorded in
the environment under the trial's seed); the methods use their documented
default hyper-parameters unless ``dmp_params`` / ``gmr_params`` (or, for
other registered methods, ``method_params``) say otherwise; the DMP gains of
``dmp_params`` are shared by the four DMPs, so that every DMP runs with the
same tuning.

The methods each experiment runs when none are given are registered with the
experiment (:meth:`Settings.default_methods` asks the registry): the four DMPs
(:data:`DMP_METHODS`: the geometry-aware one and the Euclidean, Cholesky and
Log-Euclidean baselines) nearly everywhere, with the Riemannian GMM/GMR beside
them where the paper compares it (``compare``, ``lasa``), and every
registered method in ``bench`` (:func:`registered_methods`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

__all__ = ["DEFAULT_SEEDS", "DMP_METHODS", "PAPER_TABLE_I", "QUICK_SEEDS", "SHARED_DMP_GAINS",
           "Settings", "registered_methods"]

#: Seeds of the default run; each trial derives its own stream from them.
DEFAULT_SEEDS: tuple[int, ...] = (0, 1, 2)
#: Seeds of ``--quick``.
QUICK_SEEDS: tuple[int, ...] = (0,)

#: The four DMPs, in table order: SPD-DMP, then the baselines the paper argues against;
#: the default set of the experiments that compare DMPs (each experiment names its
#: own default methods when it registers).
DMP_METHODS: tuple[str, ...] = ("spd-dmp", "euclidean-dmp", "cholesky-dmp", "log-euclidean-dmp")

#: The methods that take the entries of ``Settings.dmp_params`` they accept (the
#: gains, basis functions and regularization SPD-DMP uses), so that every DMP runs
#: with the same tuning; not tied to :data:`DMP_METHODS`.
SHARED_DMP_GAINS: frozenset[str] = frozenset({"euclidean-dmp", "cholesky-dmp",
                                              "log-euclidean-dmp"})

#: The paper's Table I (MATLAB on an i9-8950HK), seconds: model -> (learning, reproduction).
PAPER_TABLE_I: dict[str, tuple[float, float]] = {
    "gmr-1": (2.8354, 1.0788),
    "gmr-4": (9.9459, 3.9176),
    "gmr-7": (16.3209, 6.1992),
    "gmr-10": (22.2517, 8.3852),
    "spd-dmp": (0.0941, 0.4214),
}


@dataclass(frozen=True)
class Settings:
    """Settings of the three experiments.

    Attributes
    ----------
    demo_params : dict
        Keyword arguments of :func:`spd_envs.demos.rotating_stiffness` beyond
        its defaults (none: 400 samples at 10 ms, eigenvalues 400 and 100 N/m,
        90-degree rotation).
    env_params : dict
        Keyword arguments of ``gym.make("spd_envs/MassSpringDamper-v0")``
        beyond those the harness sets (matrix size, control period and horizon
        from the demonstration).
    dmp_params : dict
        Hyper-parameters of :class:`methods.SPDDMP` (its defaults when empty);
        those the methods of :data:`SHARED_DMP_GAINS` take (the gains, the
        basis, the regularization) go to them too.
    gmr_states : tuple of int
        Numbers of states of the Riemannian GMM/GMR compared by ``compare``
        (paper: 1, 4, 7, 10).
    lasa_gmr_states : tuple of int
        Numbers of states of the GMM/GMR compared by ``lasa`` (one state
        cannot follow a letter).
    gmr_params : dict
        Other hyper-parameters of :class:`methods.RiemannianGMR`; ``random_state``
        is drawn per trial from the trial's seed.
    method_params : dict of str to dict
        Hyper-parameters of other registered methods, by registered name
        (:func:`methods.available`); their defaults when absent.
    switch_fraction : float
        Goal switch at this fraction of the movement's duration (paper: the middle).
    switch_angle : float
        The new goal is the demonstrated goal rotated by this angle, radians
        (paper: 90 degrees, so the vertically aligned goal becomes horizontal).
    goal_tolerance : float
        Log-Euclidean distance to the new goal within which the goal counts as
        reached at the end (1e-3, the accuracy SPD-DMP is held to).
    timing_repeat, timing_warmup : int
        Timed repeats and untimed warm-up calls for learning and reproduction
        times (:func:`evaluation.timing.time_call`), measured one job at a time.
    ellipse_every : int
        Draw one stiffness ellipse every this many samples in the figures.
    """

    demo_params: dict[str, Any] = field(default_factory=dict)
    env_params: dict[str, Any] = field(default_factory=dict)
    dmp_params: dict[str, Any] = field(default_factory=dict)
    gmr_states: tuple[int, ...] = (1, 4, 7, 10)
    lasa_gmr_states: tuple[int, ...] = (4, 7, 10)
    gmr_params: dict[str, Any] = field(default_factory=dict)
    method_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    switch_fraction: float = 0.5
    switch_angle: float = math.pi / 2
    goal_tolerance: float = 1e-3
    timing_repeat: int = 15
    timing_warmup: int = 2
    ellipse_every: int = 20

    @classmethod
    def default(cls) -> Settings:
        """The default run of ``spd-eval`` (under a minute on two cores)."""
        return cls()

    @classmethod
    def quick(cls) -> Settings:
        """``--quick``: the same experiments with few timing repeats (a few seconds)."""
        return replace(cls(), timing_repeat=2, timing_warmup=1)

    def params_of(self, name: str) -> dict[str, Any]:
        """Hyper-parameters of the registered method ``name`` (a name, not a spec).

        ``dmp_params`` for SPD-DMP and ``gmr_params`` for GMR (over
        ``method_params[name]``); for the methods of :data:`SHARED_DMP_GAINS`
        the entries of ``dmp_params`` they take, under ``method_params[name]``.
        """
        from methods import registry  # here: importing the settings imports no method

        builtin = {"spd-dmp": self.dmp_params, "gmr": self.gmr_params}.get(name, {})
        shared = {}
        if name in SHARED_DMP_GAINS:
            shared = {k: v for k, v in self.dmp_params.items() if registry.accepts(name, k)}
        return {**shared, **self.method_params.get(name, {}), **builtin}

    def default_methods(self, experiment: str) -> list[str]:
        """The methods the registered ``experiment`` runs by default under these settings.

        Each experiment registers its default methods with
        :func:`evaluation.registry.register_experiment` (the four DMPs of
        :data:`DMP_METHODS` for ``reproduce`` and ``goal-switch``, GMR with each
        number of states of ``gmr_states`` before them for ``compare``, GMR with
        ``lasa_gmr_states`` after them for ``lasa``, ...); this asks the registry.

        Raises
        ------
        ValueError
            For an experiment that is not registered, or registered without
            default methods (``bench`` has its own sizes: :func:`registered_methods`).
        """
        import evaluation.experiments  # noqa: F401 - registers the built-in experiments
        from evaluation.registry import experiment as registered

        specs = registered(experiment).methods_for(self)
        if specs is None:
            raise ValueError(f"experiment {experiment!r} registered no default methods")
        return specs

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready copy."""
        return asdict(self)


def registered_methods(gmr_states: Sequence[int]) -> list[str]:
    """Every registered method, ``gmr`` once per number of states of ``gmr_states``.

    The default of ``spd-eval bench``, in the order of ``compare``: the
    GMM/GMR with each of ``gmr_states`` states, the four DMPs of
    :data:`DMP_METHODS`, then any other method (registered by a plug-in or
    the user) in registration order.
    """
    from methods import registry

    names = registry.available()
    out = [f"gmr-{k}" for k in gmr_states] if "gmr" in names else []
    out += [name for name in DMP_METHODS if name in names]
    return out + [name for name in names if name != "gmr" and name not in DMP_METHODS]
