"""A sweep that cannot fit the machine is refused before anything compiles,
naming the field and both numbers; the estimate is a lower bound of what
XLA allocates, so nothing that could run is refused."""

import pathlib

import jax
import pytest

from gepjax.errors import UserError
from gepjax.experiments import limits
from gepjax.experiments import sweep as sweeps
from gepjax.experiments.config import ConfigError

XOR = pathlib.Path(__file__).resolve().parents[2] / "configs" / "xor.toml"


@pytest.mark.parametrize(
    "override, field",
    [
        ("population=1000000000", "population"),
        ("runs=100000000", "runs"),
        ("weight_array_size=1000000000", "weight_array_size"),
        ("generations=2000000000", "generations"),
        ("chunk=2000000000", "chunk"),
    ],
)
def test_a_sweep_beyond_the_memory_is_refused_by_plan(override, field):
    with pytest.raises(ConfigError) as e:
        sweeps.plan(XOR, [override])
    assert e.value.key == field
    have = limits.device_memory(jax.devices()[0])
    assert f"{have / 1e9:.1f} GB" in str(e.value) and "needs at least" in str(e.value)


def test_memory_is_the_devices_or_the_machines():
    assert limits.host_memory() > 0
    assert limits.device_memory(jax.devices()[0]) > 0


@pytest.mark.parametrize(
    "bad, field",
    [
        (dict(unroll=0), "unroll"),
        (dict(unroll=-3), "unroll"),
        (dict(unroll=1.5), "unroll"),
        (dict(devices=["cpu:0"]), "devices"),
    ],
)
def test_plan_refuses_bad_arguments(bad, field):
    with pytest.raises(UserError) as e:
        sweeps.plan(XOR, **bad)
    assert e.value.field == field and "\n" not in str(e.value)


def test_the_estimate_is_a_lower_bound_of_xlas_memory():
    from gepjax.experiments.programs import AXIS, P, _compiled_chunk, _programs, _to_global

    p = sweeps.plan(XOR, ["runs=2", "population=200", "generations=2", "chunk=2"])
    prog = p.programs[0]
    init_fn, chunk_fn = _programs(prog.static, p.mesh)
    states = init_fn(_to_global(prog.batch.key_data, p.mesh, P(AXIS)))
    compiled, _ = _compiled_chunk(prog.static, p.mesh, chunk_fn, states, _to_global(prog.batch.params, p.mesh, P(AXIS)))
    m = compiled.memory_analysis()
    xla = m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes - m.alias_size_in_bytes
    need = limits.sweep_bytes(
        p.variants[0].config, len(prog.batch.key_data), p.mesh.devices.size, prog.static.shard, prog.static.block
    )
    assert 0 < need.device * p.mesh.devices.size <= xla
