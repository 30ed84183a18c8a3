"""The Policy interface shared by every method of the package.

A policy learns an SPD-valued profile from demonstrations and gives it back
either whole (:meth:`Policy.reproduce`) or one control period at a time
(:meth:`Policy.reset` then :meth:`Policy.act`), so that the evaluation treats
all methods alike and any of them can drive the Gymnasium environment.
"""

from __future__ import annotations

import inspect
import json
import os
import warnings
import zipfile
from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from spd_envs import Demonstration, __version__
from spd_envs.manifold import is_spd

__all__ = [
    "Policy",
    "GoalSwitchingNotSupported",
    "NotFittedError",
    "as_demonstrations",
    "load",
]

P = TypeVar("P", bound="Policy")

#: Name of the JSON metadata entry inside a saved ``.npz`` file.
METADATA_KEY = "__metadata__"
FILE_FORMAT = "spd-dmp-policy"
#: Layout version of saved files; files of a later version are refused by :func:`load`.
FORMAT_VERSION = 1


class NotFittedError(RuntimeError):
    """A policy was used before :meth:`Policy.fit`."""


class GoalSwitchingNotSupported(RuntimeError):
    """The method has no goal to switch (``supports_goal_switching`` is False)."""


def as_demonstrations(
    demos: Demonstration | Sequence[Demonstration], *, min_samples: int = 3
) -> list[Demonstration]:
    """Validate ``fit``'s argument: one demonstration or a non-empty sequence.

    Parameters
    ----------
    demos : Demonstration or sequence of Demonstration
    min_samples : int
        Fewest samples accepted in each demonstration.

    Returns
    -------
    list of Demonstration

    Raises
    ------
    ValueError
        On an argument that is not a demonstration or a sequence of them, an
        empty sequence, a demonstration with fewer than ``min_samples``
        samples, or demonstrations of different matrix sizes.
    """
    if isinstance(demos, Demonstration):
        items = [demos]
    elif isinstance(demos, Iterable) and not isinstance(demos, (str, bytes, np.ndarray)):
        items = list(demos)
    else:
        raise ValueError(
            "demos must be a spd_envs.Demonstration or a sequence of them; found "
            f"{type(demos).__name__} (wrap arrays with spd_envs.Demonstration(t=..., X=...))"
        )
    if not items:
        raise ValueError("demos must hold at least one Demonstration; found none")
    for k, demo in enumerate(items):
        if not isinstance(demo, Demonstration):
            raise ValueError(
                f"demos[{k}] must be a spd_envs.Demonstration; found {type(demo).__name__} "
                "(wrap arrays with spd_envs.Demonstration(t=..., X=...))"
            )
        if demo.n_samples < min_samples:
            raise ValueError(
                f"demos[{k}] must have at least {min_samples} samples; found {demo.n_samples}"
            )
    sizes = sorted({demo.dim for demo in items})
    if len(sizes) > 1:
        raise ValueError(
            f"all demos must hold matrices of the same size; found sizes {sizes} "
            f"({[demo.dim for demo in items]} in order)"
        )
    return items


class Policy(ABC):
    """Common interface of the methods that learn SPD-valued skills.

    Subclasses store only their hyper-parameters in ``__init__`` (keyword
    arguments with the same names as attributes, as in scikit-learn), learn in
    :meth:`fit`, name learned attributes with a trailing underscore, and list
    those to save in ``_fitted_attributes``.

    Attributes
    ----------
    supports_goal_switching : bool
        Whether :meth:`set_goal` and ``reproduce(goal_switch=...)`` are available.
    autonomous : bool
        Whether the policy is state-driven: an autonomous dynamical system in
        the state alone (no phase or clock), as SDS-RM is, whose
        ``reproduce(t, start=X_0)`` integrates it on the grid ``t``; the R-LASA
        experiment integrates it until it converges. False (time-driven) by default.
    """

    supports_goal_switching: ClassVar[bool] = False
    autonomous: ClassVar[bool] = False
    #: Key of the method in saved files: its name in :mod:`methods.registry`
    #: (the registered name when left empty).
    method: ClassVar[str] = ""
    #: Learned attributes written by :meth:`save` (arrays or scalars).
    _fitted_attributes: ClassVar[tuple[str, ...]] = ()
    #: Fitted attributes that may hold NaN (as a "not applicable" marker); every
    #: other one is refused by :meth:`load` unless finite.
    _nan_attributes: ClassVar[tuple[str, ...]] = ()
    #: Whether :meth:`reproduce` returns SPD matrices from every valid input. The
    #: entry-wise baseline sets it False: its profile may leave the cone, as computed.
    spd_output: ClassVar[bool] = True

    # ------------------------------------------------------------------ learning

    @abstractmethod
    def fit(self: P, demos: Demonstration | Sequence[Demonstration]) -> P:
        """Learn from one demonstration or a sequence of them; return ``self``."""

    @abstractmethod
    def reproduce(
        self,
        t: ArrayLike | None = None,
        *,
        goal: ArrayLike | None = None,
        goal_switch: tuple[float, ArrayLike] | None = None,
    ) -> NDArray[np.float64]:
        """The whole SPD profile on the time grid ``t``, shape ``(T, m, m)``.

        Parameters
        ----------
        t : array_like, shape (T,), optional
            Times; the (first) demonstration's by default.
        goal : array_like, shape (m, m), optional
            A new goal, where the method has one.
        goal_switch : (float, array_like), optional
            ``(t_switch, new_goal)``: the goal changes at ``t_switch``.
        """

    # ------------------------------------------------------------------ online

    @abstractmethod
    def reset(self, *, dt: float, goal: ArrayLike | None = None) -> None:
        """Start an online rollout with control period ``dt``."""

    @abstractmethod
    def act(self, observation: ArrayLike | None = None) -> NDArray[np.float64]:
        """Return the SPD matrix for the current control period and step on."""

    def set_goal(self, goal: ArrayLike) -> None:
        """Switch the goal during an online rollout."""
        self._refuse_goal_switching("set_goal")

    def _refuse_goal_switching(self, what: str) -> None:
        raise GoalSwitchingNotSupported(
            f"{type(self).__name__} has no goal to switch, so {what} is not available "
            "(supports_goal_switching is False); use a method whose "
            "supports_goal_switching is True, such as methods.SPDDMP"
        )

    # ------------------------------------------------------------------ parameters

    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [
            name
            for name, p in signature.parameters.items()
            if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self) -> dict[str, Any]:
        """Hyper-parameters, as passed to ``__init__``."""
        return {name: getattr(self, name) for name in self._param_names()}

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"

    @property
    def is_fitted(self) -> bool:
        """Whether :meth:`fit` has run."""
        return all(hasattr(self, name) for name in self._fitted_attributes)

    def _check_fitted(self) -> None:
        if not self.is_fitted:
            raise NotFittedError(
                f"this {type(self).__name__} is not fitted yet; call fit(demos) first"
            )

    # ------------------------------------------------------------------ persistence

    def _restore(self) -> None:
        """Rebuild derived state after :meth:`load` set the fitted attributes."""

    def save(self, path: str | os.PathLike) -> None:
        """Write the fitted policy to an ``.npz`` file with JSON metadata.

        The file holds the learned arrays and a JSON entry with the method,
        the package version and the hyper-parameters; :meth:`load` reads it
        with ``allow_pickle=False``, so loading never runs code.
        """
        self._check_fitted()
        params = self.get_params()
        try:
            json.dumps(params)
        except TypeError as exc:
            raise ValueError(
                f"hyper-parameters of {type(self).__name__} must be JSON-serializable "
                f"to be saved; {exc}"
            ) from None
        meta = {
            "format": FILE_FORMAT,
            "format_version": FORMAT_VERSION,
            "method": _saved_key(type(self)),
            "version": __version__,
            "params": params,
            "attributes": list(self._fitted_attributes),
        }
        arrays = {name: np.asarray(getattr(self, name)) for name in self._fitted_attributes}
        for name, arr in arrays.items():
            if arr.dtype == object:
                raise ValueError(f"fitted attribute {name} is not a numeric array")
        with open(path, "wb") as fh:
            np.savez(fh, **{METADATA_KEY: np.array(json.dumps(meta))}, **arrays)

    @classmethod
    def load(cls: type[P], path: str | os.PathLike) -> P:
        """Read a policy written by :meth:`save`.

        Every method's file gets the same checks: each learned array must be
        real and numeric (no strings, complex or objects) and finite (except
        the ``_nan_attributes``), the method's own ``_restore`` checks its
        shapes and invariants, and the loaded policy must reproduce its skill
        on its default grid as finite (SPD, where ``spd_output``) matrices,
        so that a file that loads also works.

        Raises
        ------
        ValueError
            If the file is not a saved policy, is corrupt or inconsistent, or
            holds another method.
        """
        meta, arrays = _read(path)
        saved = _class_for(meta["method"])
        if not issubclass(saved, cls):
            raise ValueError(
                f"{os.fspath(path)!r} holds a {meta['method']!r} policy, not "
                f"{cls.method or cls.__name__!r}; use methods.load(path) to load any method"
            )
        return _build(saved, meta, arrays)


def _class_for(key: str) -> type[Policy]:
    # methods.registry imports this module for Policy, so it is imported here
    from methods import registry

    return registry.policy_class(key)


def _saved_key(cls: type[Policy]) -> str:
    """The key :meth:`Policy.save` writes: ``cls.method``, else the registered name."""
    from methods import registry

    if cls.method:
        key = cls.method
    else:
        names = [n for n in registry.available() if registry.entry(n).policy_class is cls]
        if not names:
            raise ValueError(
                f"{cls.__name__} is not a registered method, so a saved file could not be "
                f"loaded; register it with methods.register('name', {cls.__name__}) first"
            )
        key = names[0]
    try:
        found = _class_for(key)
    except ValueError:
        found = None
    if found is not cls:
        raise ValueError(
            f"{cls.__name__} would be saved as method {key!r}, which loads as "
            f"{getattr(found, '__name__', 'no registered class')}; register {cls.__name__} "
            "with methods.register and give it its own `method` key"
        )
    return key


def _read(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, NDArray]]:
    where = repr(os.fspath(path))
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError(
                f"{where} is not a saved spd-dmp policy: it holds a single array (.npy), not "
                "the .npz archive Policy.save writes"
            )
        with data:
            if METADATA_KEY not in data.files:
                raise ValueError(f"{where} is not a saved spd-dmp policy (no metadata entry)")
            meta = json.loads(str(data[METADATA_KEY][()]))
            arrays = {name: data[name] for name in data.files if name != METADATA_KEY}
    except (OSError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as exc:
        raise ValueError(f"{where} is not a readable spd-dmp policy file: {exc}") from None
    except ValueError as exc:
        if "is not a saved spd-dmp policy" in str(exc):
            raise
        # np.load raises ValueError for pickled object arrays with allow_pickle=False
        raise ValueError(f"{where} is not a valid spd-dmp policy file: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FILE_FORMAT:
        raise ValueError(f"{where} is not a saved spd-dmp policy (unknown format)")
    _check_format_version(meta, where)
    method = meta.get("method")
    try:
        cls = _class_for(method)
    except ValueError as exc:
        raise ValueError(f"{where} holds an unknown method {method!r}: {exc}") from None
    listed = meta.get("attributes", [])
    if not isinstance(listed, list) or not all(isinstance(name, str) for name in listed):
        raise ValueError(f"{where} is not a valid spd-dmp policy file: bad attribute list")
    expected = cls._fitted_attributes
    missing = [name for name in dict.fromkeys((*listed, *expected)) if name not in arrays]
    if missing or not isinstance(meta.get("params"), dict):
        raise ValueError(f"{where} is incomplete: missing {missing or 'params'}")
    return meta, arrays


def _check_format_version(meta: dict[str, Any], where: str) -> None:
    """Refuse a file whose layout is newer than this package reads.

    Files written before ``format_version`` existed have layout 1.
    """
    version = meta.get("format_version", 1)
    writer = meta.get("version")
    if not isinstance(writer, str):
        raise ValueError(
            f"{where} is not a valid spd-dmp policy file: its version field must be the "
            f"package version string; found {writer!r}"
        )
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(
            f"{where} is not a valid spd-dmp policy file: format_version must be an integer "
            f">= 1; found {version!r}"
        )
    if version > FORMAT_VERSION:
        raise ValueError(
            f"{where} has file format version {version} (written by spd-dmp {writer}); this "
            f"spd-dmp {__version__} reads versions up to {FORMAT_VERSION}: upgrade spd-dmp "
            "to load it"
        )


def _build(cls: type[P], meta: dict[str, Any], arrays: dict[str, NDArray]) -> P:
    try:
        policy = cls(**meta["params"])
    except TypeError as exc:
        raise ValueError(f"saved hyper-parameters do not fit {cls.__name__}: {exc}") from None
    try:
        for name in cls._fitted_attributes:
            value = _check_saved_array(arrays[name], name, name in cls._nan_attributes)
            setattr(policy, name, value.item() if value.ndim == 0 else value)
        policy._restore()
        _check_reproduction(policy)
    except (ValueError, TypeError, IndexError, KeyError, np.linalg.LinAlgError) as exc:
        # the file's arrays are foreign data: any failure to rebuild is a bad file
        raise ValueError(f"the saved {cls.__name__} is inconsistent: {exc}") from None
    return policy


def _check_saved_array(value: NDArray, name: str, nan_allowed: bool) -> NDArray:
    """A saved array if it is real, numeric and finite (NaN allowed where declared)."""
    if value.dtype.kind not in "biuf":
        raise ValueError(
            f"{name} must be a real numeric array; found dtype {value.dtype} "
            "(strings, complex numbers and objects are not a fitted policy's data)"
        )
    if value.dtype.kind == "f":
        bad = ~np.isfinite(value) & ~(np.isnan(value) if nan_allowed else False)
        if np.any(bad):
            raise ValueError(f"{name} must be finite; found {int(np.count_nonzero(bad))} "
                             "NaN or inf entries")
    return value


def _check_reproduction(policy: Policy) -> None:
    """Refuse a restored policy whose default reproduction is not finite (SPD)."""
    with warnings.catch_warnings():
        # the caller's own reproduce warns again; here only the result counts
        warnings.simplefilter("ignore")
        try:
            out = np.asarray(policy.reproduce())
        except (FloatingPointError, OverflowError, ZeroDivisionError) as exc:
            raise ValueError(f"its reproduction fails: {exc}") from None
    ok = np.all(np.isfinite(out)) and (not policy.spd_output or bool(np.all(is_spd(out))))
    if not ok:
        raise ValueError(
            "its reproduction on its own time grid is not "
            + ("a finite SPD profile" if policy.spd_output else "finite")
        )


def load(path: str | os.PathLike) -> Policy:
    """Load any saved policy, dispatching on the method named in its metadata."""
    meta, arrays = _read(path)
    return _build(_class_for(meta["method"]), meta, arrays)
