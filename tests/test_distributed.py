"""caustic_frames across processes: two local processes joined by ``jax.distributed.initialize``
(gloo CPU collectives, two forced host devices each) render on one global mesh of four devices
and each return the full frames, equal to a one-process run. (One call per process: every
caustic_frames call compiles its program, ~10 s here; the default batch, agreed between the
processes, is what examples/frames_on_hosts.py uses.)"""

import os
import socket
import subprocess
import sys
import textwrap
import time

import jax.numpy as jnp
import numpy as np

import jaxcaustics as jc

_CHILD = textwrap.dedent("""
    import sys
    import jax, numpy as np
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, jaxcaustics as jc
    port, pid, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=pid)
    assert jax.process_count() == 2 and jax.process_index() == pid, (jax.process_count(), jax.process_index())
    assert len(jax.devices()) == 4 and len(jax.local_devices()) == 2, (jax.devices(), jax.local_devices())
    two_pi = 2 * np.pi
    w = jc.SineSeries(jnp.array([0.004, 0.002]), jnp.array([3 * two_pi, -2 * two_pi]),
                      jnp.array([two_pi, 5 * two_pi]), jnp.array([0.3, 1.1]), size=1.0, resolution=16)
    times = np.linspace(0.0, 1.0, 6)
    calls = []
    # batch 1: 4 frames per call (one per global device), the second call padded
    got = jc.caustic_frames(w, times, depth=0.4, resolution=16, batch=1, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(4, 6), (6, 6)], calls
    np.save(out, got)
    print("DONE", pid, got.shape)
""")


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _series():  # tests/test_waves.py's _series at resolution 16
    two_pi = 2 * np.pi
    return jc.SineSeries(jnp.array([0.004, 0.002]), jnp.array([3 * two_pi, -2 * two_pi]), jnp.array([two_pi, 5 * two_pi]),
                         jnp.array([0.3, 1.1]), size=1.0, resolution=16)


def test_caustic_frames_on_two_processes_equal_one_process(tmp_path):
    port = _free_port()
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2", JAXCAUSTICS_NO_CACHE="1")
    outs = [tmp_path / f"frames{i}.npy" for i in range(2)]
    procs = [subprocess.Popen([sys.executable, "-c", _CHILD, str(port), str(i), str(outs[i])], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(2)]
    deadline = time.monotonic() + 50
    try:  # meanwhile, the one-process frames here (one device)
        ref = jc.caustic_frames(_series(), np.linspace(0.0, 1.0, 6), depth=0.4, resolution=16, batch=1)
    except BaseException:
        for p in procs:
            p.kill()
            p.communicate()
        raise
    results = []
    for i, p in enumerate(procs):
        try:
            out, err = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            for q in procs[i:]:  # this one and those not waited for yet (a hung collective)
                q.kill()
            out, err = p.communicate()
            err += "\n[killed: past the test's 50 s limit]"
        results.append((out, err))
    for i, (p, (out, err)) in enumerate(zip(procs, results)):
        assert p.returncode == 0, f"process {i} exited with {p.returncode}\n--- stdout\n{out[-2000:]}\n--- stderr\n{err[-4000:]}"
    assert ref.shape == (6, 16, 16) and ref.dtype == np.float64
    got = [np.load(o) for o in outs]
    for g in got:
        assert g.shape == (6, 16, 16)
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got[0], got[1])  # every process returns the same full array
