"""Caustic frames of moving water rendered by several processes (hosts) at once.

Every process runs this same script with its own process id; ``jax.distributed.initialize``
joins them, ``jc.caustic_frames`` shards the frames over all their devices and gathers the maps
to every process, and process 0 alone writes them (frames.npy, raw W/m², and frames.gif).

    python examples/frames_on_hosts.py --local 2          # starts 2 local processes itself (CPU, gloo)
    # one process of a cluster: on each host, with its own JAX_PROCESS_ID (0 .. N-1)
    JAX_COORDINATOR_ADDRESS=host0:1234 JAX_NUM_PROCESSES=N JAX_PROCESS_ID=i python examples/frames_on_hosts.py
    srun python examples/frames_on_hosts.py               # SLURM / Open MPI: detected by jax.distributed.initialize()
    python examples/frames_on_hosts.py                    # none of these: one process, all local devices

Options: --frames T, --resolution M (mesh and map), --out folder, --devices D (forced host
devices per process; CPU only). See the README section "Running on several hosts".
"""

import argparse
import os
import pathlib
import socket
import subprocess
import sys
import time

import numpy as np


def _args():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--local", type=int, metavar="N", help="start N processes on this machine and wait for them")
    p.add_argument("--frames", type=int, default=24)
    p.add_argument("--resolution", type=int, default=128)
    p.add_argument("--devices", type=int, help="forced host (CPU) devices per process: XLA_FLAGS")
    p.add_argument("--out", default="frames_out")
    return p.parse_args()


def _launch(args):
    """--local N: this script N times, process ids 0 .. N-1, one coordinator on a free port."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    child = ["--frames", str(args.frames), "--resolution", str(args.resolution), "--out", args.out]
    child += ["--devices", str(args.devices)] if args.devices else []
    procs = []
    for i in range(args.local):
        env = dict(os.environ, JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES=str(args.local),
                   JAX_PROCESS_ID=str(i), JAX_PLATFORMS=os.environ.get("JAX_PLATFORMS", "cpu"))
        procs.append(subprocess.Popen([sys.executable, __file__, *child], env=env))
    return max(p.wait() for p in procs)


def _join():
    """Join the cluster: explicit environment variables, else JAX's auto-detection (SLURM,
    Open MPI, Kubernetes, Cloud TPU), else stay one process."""
    import jax

    address = os.environ.get("JAX_COORDINATOR_ADDRESS")
    if address:
        jax.distributed.initialize(coordinator_address=address, num_processes=int(os.environ["JAX_NUM_PROCESSES"]),
                                   process_id=int(os.environ["JAX_PROCESS_ID"]))
    else:
        try:
            jax.distributed.initialize()  # a cluster JAX knows, or ValueError
        except ValueError:
            pass


def main():
    args = _args()
    if args.local:
        return _launch(args)
    if args.devices:
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.devices}"
    import jax
    import jax.numpy as jnp

    import jaxcaustics as jc
    from jaxcaustics.internal import DEFAULT_DEPTH, default_waves, tone_map

    _join()
    me, n = jax.process_index(), jax.process_count()
    print(f"process {me} of {n}: {jax.local_device_count()} of {jax.device_count()} devices", flush=True)
    w0 = default_waves(args.resolution, jnp.float32)  # the default scene, set in motion; loops every 4 s
    waves = jc.SineSeries(w0.amplitude, w0.kx, w0.ky, w0.phase, size=w0.size, resolution=args.resolution, period=4.0)
    times = np.linspace(0.0, 4.0, args.frames, endpoint=False)  # every process: all the times
    t = time.perf_counter()
    maps = jc.caustic_frames(waves, times, depth=DEFAULT_DEPTH, resolution=args.resolution,
                             progress=(lambda d, total: print(f"  {d}/{total} frames", flush=True)) if me == 0 else None)
    dt = time.perf_counter() - t
    assert maps.shape == (args.frames, args.resolution, args.resolution)  # on every process
    if me == 0:  # the same full array everywhere: one writer
        import imageio.v3 as iio

        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        np.save(out / "frames.npy", maps.astype(np.float64))
        white = float(np.percentile(maps, 99.5))
        iio.imwrite(out / "frames.gif", np.stack([tone_map(m, white)[0] for m in maps]), duration=4000 / args.frames, loop=0)
        print(f"{args.frames} frames of {args.resolution}^2 on {jax.device_count()} devices in {n} processes: {dt:.1f} s "
              f"(incl. compile); wrote {out / 'frames.npy'} and {out / 'frames.gif'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
