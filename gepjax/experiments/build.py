"""From a scalar config to what the engine runs: the static task, its traced
per-instance parameters (asked of the registered problem) and the traced
:class:`~gepjax.evolve.EvolveParams` of one variant."""

from __future__ import annotations

import jax.numpy as jnp

from gepjax.activations import eval_params
from gepjax.errors import SpecError, UserError
from gepjax.evolve import EvolveParams
from gepjax.experiments.fields import ConfigError
from gepjax.operators import OperatorRates
from gepjax.selection import transform_id
from gepjax.task import Instance, Task


def build_task(cfg, unroll: int = 1, group=None) -> Task:
    """The static task of a config (one per compiled program); ``group``:
    the scalar configs of every variant sharing that program."""
    try:
        return cfg.problem.task(cfg, unroll=unroll, group=group)
    except ConfigError:
        raise
    except UserError as e:
        raise ConfigError(e.field or "task", e.message) from None


def instances(cfg) -> list[Instance]:
    """One :class:`~gepjax.task.Instance` per entry of ``cfg.rooms``:
    traced task parameters and maximum fitness."""
    try:
        return cfg.problem.instances(cfg)
    except ConfigError:
        raise
    except UserError as e:
        raise ConfigError(e.field or "rooms", e.message) from None


def eval_params_of(cfg):
    """The traced neuron-output parameters (equations 4-7 and 9) of a scalar config."""
    spec = cfg.spec()
    act = cfg.activation if spec.neural else "linear"
    try:
        return eval_params(
            act,
            bool(cfg.scaled) if spec.neural else False,
            float(cfg.ramp_lambda),
            float(cfg.ramp_eps),
            tuple(cfg.scale_range),
            spec=spec,
        )
    except SpecError as e:
        raise ConfigError(e.field or "activation", e.message) from None


def evolve_params(cfg, task_p) -> EvolveParams:
    """The traced parameters of one (variant, instance): activation and
    scaling (equations 4-7, 9), Table III's operator rates, the selection
    transform and the task's parameters."""
    rates = OperatorRates(**{k: jnp.asarray(v, jnp.float32) for k, v in cfg.rates().items()})
    return EvolveParams(eval_params_of(cfg), rates, transform_id(cfg.selection), task_p)
