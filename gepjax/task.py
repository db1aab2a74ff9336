"""The task protocol and the task registry: how a problem plugs into the engine.

The engine never imports a simulator: a :class:`Task` is a pure fitness
function over a batch of decoded programs, plus its one success rule.  A
:class:`Problem` is the declaration a runner asks instead of testing a task's
name: inputs, outputs, instances, the config fields it adds and their
checks, and optional hooks (figures, rollouts, export).  Problems are
registered by name (:func:`register_task`), in the way of gymnax's
``registration.py``, and built by :func:`make_task`.

A :class:`Task` is static configuration (hashable: it is a static argument of
the jitted generation), while ``task_params`` is a traced pytree (room arrays,
penalties, fitness cases) that rides in ``EvolveParams.task`` and can carry a
sweep axis.

Protocol::

    fitness(programs, key, task_params) -> (pop,) f32

``programs`` is ``jax.vmap(program.decode, in_axes=(None, 0, None))`` of the
population: every leaf has a leading ``pop`` axis.  Higher fitness is
better; NaN is allowed and counts as the worst.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping, NamedTuple, Optional, Sequence

import jax
import jax.numpy as jnp

from gepjax.errors import UserError

FitnessFn = Callable[[Any, jax.Array, Any], jax.Array]

# A run succeeds when its best fitness reaches the instance's maximum within
# this tolerance (fitness sums in float32): the one success rule.
SUCCESS_TOL = 1e-3


class Task(NamedTuple):
    """A problem as the engine sees it.

    Attributes:
        fitness: ``fitness(programs, key, task_params) -> (pop,) f32``.
        max_fitness: the best attainable fitness when it does not depend on
            the instance (XOR: 4); instances may give their own.
        name: for reports.
        express: how the population becomes what ``fitness`` reads;
            ``None`` (the default) means ``vmap(program.decode)``.
        success_level: an absolute fitness a run must reach to succeed,
            when success is not "the maximum" (symbolic regression: an MSE
            below 1e-4); ``None`` means ``max_fitness - SUCCESS_TOL``.

    Build a task once and reuse the object: it is hashed as a static jit
    argument, so a fresh closure per call would recompile.
    """

    fitness: FitnessFn
    max_fitness: Optional[float] = None
    name: str = "task"
    express: Optional[Callable[[Any, Any, Any], Any]] = None
    success_level: Optional[float] = None


def success_level(task: Task, max_fitness: Optional[float] = None) -> float:
    """The fitness a run must reach to succeed: the one success rule.

    Args:
        task: the task.
        max_fitness: the instance's maximum (a room's wall-adjacent cells);
            defaults to ``task.max_fitness``.

    Returns:
        ``task.success_level`` when set, else ``max_fitness - SUCCESS_TOL``.

    Examples:
        >>> t = Task(fitness=None, max_fitness=4.0)
        >>> success_level(t), success_level(t, 72.0)
        (3.999, 71.999)
    """
    if task.success_level is not None:
        return float(task.success_level)
    m = task.max_fitness if max_fitness is None else max_fitness
    if m is None:
        raise ValueError(f"task {task.name!r} has neither success_level nor max_fitness")
    return float(m) - SUCCESS_TOL


def succeeded(task: Task, best_fitness, max_fitness: Optional[float] = None) -> jax.Array:
    """Whether best fitnesses (any shape, e.g. one per run) succeed
    (:func:`success_level`)."""
    return jnp.asarray(best_fitness) >= success_level(task, max_fitness)


class Instance(NamedTuple):
    """One instance of a problem (a room, a truth table): its name, its traced
    task parameters and its maximum fitness."""

    name: str
    params: Any
    max_fitness: float


class Problem:
    """The declaration of a registered problem; subclass it in one file.

    A runner (the sweep, the config checks, the report, the command line)
    asks the problem instead of testing its name.  Methods take the scalar
    config of one variant (``cfg``; any object with the config's fields).

    Attributes:
        name: the registered name (the config's ``task``).
        description: one line.
        terminals: default input names, in order.
        n_outputs: outputs a program must produce (one per gene with
            ``combine = "multi"``, else one).
        fields: extra config fields, as ``gepjax.experiments.fields.Field``
            declarations (flat TOML keys; the robot's sensing and motion).
        config_example: config overrides of a small valid run.
        hooks: optional capabilities by name, e.g. ``"figures"`` (report
            figures of a results folder), ``"rollout"``, ``"export_fields"``.
    """

    name: str = ""
    description: str = ""
    terminals: tuple[str, ...] = ()
    n_outputs: int = 1
    outputs_doc: str = "one output"
    fields: tuple = ()
    # Config overrides of a small valid run of this problem (docs, the
    # registry-parametrised tests, ``gepjax.testing``).
    config_example: dict = {}

    def default_instances(self) -> tuple[str, ...]:
        """Instance names when a config lists none (the results' room axis)."""
        return (self.name,)

    def inputs(self, cfg) -> tuple[str, ...]:
        """The terminals of a config that lists none (default
        :attr:`terminals`; a gymnax environment names its own)."""
        return tuple(self.terminals)

    def outputs(self, cfg) -> int:
        """Outputs a program of ``cfg`` must produce (default :attr:`n_outputs`)."""
        return self.n_outputs

    def check(self, cfg) -> None:
        """Cross-field checks of one scalar config; raise
        :class:`~gepjax.errors.UserError` naming the field.  The default
        requires exactly ``len(self.terminals)`` terminals."""
        if len(cfg.terminals) != len(self.terminals):
            raise UserError("terminals", f"task {self.name!r} has {len(self.terminals)} inputs "
                            f"({', '.join(self.terminals)}), got {list(cfg.terminals)}")

    def task(self, cfg, **options) -> Task:
        """The static :class:`Task` of a config (cache it per shape)."""
        raise NotImplementedError

    def instances(self, cfg) -> list[Instance]:
        """One :class:`Instance` per entry of ``cfg.rooms``."""
        raise NotImplementedError

    def program_key(self, cfg) -> tuple:
        """Values besides the static fields that split variants into separate
        compiled programs (default none)."""
        return ()

    def work(self, cfg) -> int:
        """Simulator steps per evaluation of one individual (0: no simulator)."""
        return 0

    def hook(self, name: str) -> Optional[Callable]:
        """The hook ``name`` (a method ``hook_<name>``), or ``None``."""
        return getattr(self, f"hook_{name}", None)


# --- the registry ----------------------------------------------------------

_REGISTRY: dict[str, Any] = {}  # name -> Problem factory, or "module:attr" (imported on first use)
_MADE: dict[tuple, Problem] = {}


def register_task(name: str, factory) -> None:
    """Register a problem under ``name``.

    Args:
        name: the config's ``task`` value.
        factory: a callable returning a :class:`Problem` (a subclass), or a
            ``"module.path:attribute"`` string imported on first use.

    Examples:
        >>> register_task("my-xor", "gepjax.problems.boolean:Xor")
        >>> make_task("my-xor").n_outputs
        1
    """
    if not isinstance(name, str) or not name:
        raise UserError("task", f"a task name must be a non-empty string, got {name!r}")
    _REGISTRY[name] = factory
    for k in [k for k in _MADE if k[0] == name]:
        del _MADE[k]


def _resolve(factory):
    if isinstance(factory, str):
        module, _, attr = factory.partition(":")
        factory = getattr(importlib.import_module(module), attr)
    return factory


def make_task(name: str, **kwargs) -> Problem:
    """The registered problem ``name`` (built once per keyword set).

    Built-in problems register themselves when :mod:`gepjax.problems` loads
    them; an unknown name loads them all before giving up.

    Raises:
        UserError: ``task`` is not registered (the message lists the names).

    Examples:
        >>> p = make_task("xor")
        >>> p.terminals, p.n_outputs
        (('a', 'b'), 1)
    """
    if name not in _REGISTRY:
        from gepjax import problems

        problems.load_all()
    if name not in _REGISTRY:
        raise UserError("task", f"unknown task {name!r}; registered: {', '.join(sorted(_REGISTRY))}")
    key = (name, tuple(sorted(kwargs.items())))
    if key not in _MADE:
        problem = _resolve(_REGISTRY[name])(**kwargs)
        if not problem.name:
            problem.name = name
        _MADE[key] = problem
    return _MADE[key]


def task_names() -> tuple[str, ...]:
    """Every registered task name (loading the built-in problems)."""
    from gepjax import problems

    problems.load_all()
    return tuple(sorted(_REGISTRY))


def problems_with_fields() -> list[Problem]:
    """Every registered problem, built with default arguments (for the config's
    field table)."""
    return [make_task(n) for n in task_names()]


__all__ = ["Instance", "Problem", "SUCCESS_TOL", "Task", "make_task", "register_task", "succeeded",
           "success_level", "task_names"]
