"""``isac_cosim/threads.py``: one BLAS thread even where NumPy (and its BLAS) was loaded before."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

PIN = textwrap.dedent("""
    import os
    import numpy  # loads OpenBLAS with its default thread count (one per core)
    from threadpoolctl import threadpool_info
    from isac_cosim.threads import pin_threads
    pin_threads()
    print(sorted({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}),
          os.environ["OPENBLAS_NUM_THREADS"])
""")


def test_blas_already_loaded_runs_one_thread_and_child_processes_inherit_the_variable():
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    proc = subprocess.run([sys.executable, "-c", PIN], capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["[1]", "1"]
