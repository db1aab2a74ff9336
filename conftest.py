"""Test-session setup (tests and the package's doctests).

- A persistent JAX compilation cache, so the many small jitted functions of
  the suite compile once per machine, not once per run.
- Two host CPU devices (the default of the ``gepjax`` command on this 2-core
  machine), so device-count invariance is tested in-process, without a
  subprocess per device count.
"""

import os
import pathlib

import jax

_CACHE = pathlib.Path(os.environ.get("GEPJAX_JAX_CACHE", pathlib.Path(__file__).resolve().parent / ".jax_cache"))
_CACHE.mkdir(parents=True, exist_ok=True)
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
jax.config.update("jax_num_cpu_devices", 2)
