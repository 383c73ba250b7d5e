"""The modal basis of a face: the scipy path against CalculiX S6 on the same model, in the same run.

    python bench/modes.py [--nodes 10000] [--modes 200] [--no-ccx] [--arpack] [--window N] [--block N]
                          [--profile] [--no-thread-limit] [--rotary-inertia]

Each solver runs in its own child process, so each one's peak memory (max RSS) and page faults are its own.
Prints wall time, peak memory, page faults and the frequency agreement (paired by the modal assurance criterion
in the mass product; ccx computes a fifth more modes than asked, so that the top ones have their partners).
--arpack also runs the scipy path without PARDISO (ARPACK at one shift, the fallback) and compares the two;
--window and --block set the spectrum slicing's modes per shift and vectors per block solve; --profile prints
where the scipy path's time goes (cProfile: the functions that took longest themselves, then the eigen
solver's functions with what they call, PARDISO's factorisations (Pardiso.refactor) and solves (Pardiso.solve)
apart, and how many Gram-Schmidt passes the blocks took: eigvalsh, once per pass). --no-thread-limit runs the
scipy path without holding numpy's OpenBLAS to one thread during the slicing, to measure what that gives.
--rotary-inertia also runs the scipy path with Mindlin's rotary inertia on the rotations (the mass before
Kirchhoff's became the default) and counts, for each scipy run, the modes whose kinetic energy is mostly rotation
(measured with the rotary inertia), which a thin shell should not have.
ccx S6 on a 10,000-node face (about 40,000 nodes with the midside nodes) takes tens of minutes here.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

CHILD = r"""
import json, sys, time
import numpy as np
from facemodes import config
from facemodes.capture import face
from facemodes.fem import eigen, modal_basis as fem
from facemodes.fem import shell_model
from facemodes.io.mesh import border_vertices
nodes, n_modes, solver, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4]
if int(sys.argv[5]):
    eigen.WINDOW = int(sys.argv[5])
if int(sys.argv[6]):
    eigen.BLOCK = int(sys.argv[6])
if "no-thread-limit" in sys.argv[8].split(","):
    import contextlib
    eigen.openblas_on_one_thread = contextlib.nullcontext
# The solver benchmark's model: the thin shell with its 3 mm upper face (the figures in docs/benchmarks.md), not
# the thick default coding uses.
cfg = config.validate({"thickness": {"default_mm": 1.0, "upper_mm": 3.0, "regions": []}})
v, f = face.face_mesh(nodes)
th = shell_model.ShellModel.from_config(v, f, cfg).thickness
t = time.perf_counter()
if solver == "arpack":
    eigen.have_pardiso = lambda: False
if solver in ("scipy", "arpack", "mindlin"):
    profile = None
    if sys.argv[7] == "1":
        import cProfile
        profile = cProfile.Profile()
        profile.enable()
    b = fem.modal_basis(v, f, th, n_modes=n_modes, rotary_inertia=solver == "mindlin")
    if profile is not None:
        import pstats
        profile.disable()
        stats = pstats.Stats(profile)
        stats.sort_stats("tottime").print_stats(12)
        stats.sort_stats("cumulative").print_stats("eigen.py", 12)
        stats.print_callees("_orthogonalize")
else:  # a fifth more modes, so that the scipy modes near the top have their partners among them
    b = fem.calculix_modal_basis(v, f, th, n_modes + n_modes // 5, "clamped", shell_model.Material(), "lumped",
                                 border_vertices(f), threads=2)
wall = time.perf_counter() - t
# each mode's kinetic energy in rotation, measured with the rotary inertia (ccx gives no rotations)
rotary = fem.rotary_energy_share(b) if b.rotations is not None else np.full(n_modes, np.nan)
np.savez(out, frequency_hz=b.frequency_hz, shapes=b.shapes, wall=wall, rotary=rotary,
         data=b.mass_translational.data, indices=b.mass_translational.indices, indptr=b.mass_translational.indptr,
         info=json.dumps({k: str(v) for k, v in b.provenance.items()}))
"""


def run_child(nodes, n_modes, solver, out, window, block, profile=False, without=()):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(nodes), str(n_modes), solver, out, str(window),
                             str(block), "1" if profile else "0", ",".join(without) or "-"])
    _, status, usage = os.wait4(proc.pid, 0)
    if status != 0:
        raise SystemExit(f"{solver} run failed (status {status})")
    return np.load(out), usage.ru_maxrss / 1024, usage.ru_minflt  # MiB, page faults


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--nodes", type=int, default=10000)
    p.add_argument("--modes", type=int, default=200)
    p.add_argument("--no-ccx", action="store_true", help="the scipy path only")
    p.add_argument("--arpack", action="store_true", help="also the scipy path's fallback, ARPACK at one shift")
    p.add_argument("--window", type=int, default=0, help="spectrum slicing: modes per shift (0: the package's)")
    p.add_argument("--block", type=int, default=0, help="spectrum slicing: vectors per block solve (0: the package's)")
    p.add_argument("--profile", action="store_true", help="where the scipy path's time goes (cProfile)")
    p.add_argument("--no-thread-limit", action="store_true", help="scipy path: numpy's OpenBLAS left on all threads")
    p.add_argument("--rotary-inertia", action="store_true", help="also the scipy path with Mindlin's rotary inertia")
    args = p.parse_args()
    import scipy.sparse as sp

    with tempfile.TemporaryDirectory() as tmp:
        results = {}
        solvers = ["scipy"] + (["arpack"] if args.arpack else []) + (["mindlin"] if args.rotary_inertia else [])
        for solver in solvers + ([] if args.no_ccx else ["calculix"]):
            started = time.perf_counter()
            without = ["no-thread-limit"] if args.no_thread_limit and solver == "scipy" else []
            data, rss, faults = run_child(args.nodes, args.modes, solver, os.path.join(tmp, f"{solver}.npz"),
                                          args.window, args.block, args.profile and solver == "scipy", without)
            results[solver] = data
            info = json.loads(str(data["info"]))
            print(f"{solver:9s} {args.nodes} nodes, {args.modes} modes: solve {float(data['wall']):8.1f} s, "
                  f"process {time.perf_counter() - started:8.1f} s, peak memory {rss:7.0f} MiB, {faults} page "
                  f"faults{' (' + ', '.join(without) + ')' if without else ''} "
                  f"({info.get('solver_version')}, {info.get('eigen_method', info.get('element'))}, "
                  f"{info.get('factorization', '')})")
            rotation = np.flatnonzero(data["rotary"] > 0.5)
            if solver != "calculix":
                print(f"{'':9s} modes mostly rotation (over half their kinetic energy, rotary inertia counted): "
                      f"{len(rotation)}" + (f", modes {rotation[0] + 1}-{rotation[-1] + 1}, "
                      f"{data['frequency_hz'][rotation].min():.0f}-{data['frequency_hz'][rotation].max():.0f} Hz"
                      if len(rotation) else "") + f"; mode {args.modes} at {data['frequency_hz'][-1]:.0f} Hz")
        if "arpack" in results:
            a, b = results["scipy"], results["arpack"]
            difference = np.abs(a["frequency_hz"] / b["frequency_hz"] - 1).max()
            print(f"scipy against its ARPACK fallback: frequencies within {difference:.1e} (relative), "
                  f"speed-up {float(b['wall']) / float(a['wall']):.1f} x")
        if "calculix" in results:
            b = results["calculix"]
            for name in [solver for solver in ("scipy", "mindlin") if solver in results]:
                a = results[name]
                n = a["shapes"].shape[1]
                M = sp.csr_matrix((a["data"], a["indices"], a["indptr"]), shape=(3 * n, 3 * n))
                A, B = a["shapes"].reshape(args.modes, -1), b["shapes"].reshape(len(b["shapes"]), -1)
                cross = A @ (M @ B.T)
                mac = cross**2 / np.outer(np.einsum("ij,ji->i", A, M @ A.T), np.einsum("ij,ji->i", B, M @ B.T))
                pair = mac.argmax(axis=1)
                paired = mac[np.arange(args.modes), pair]
                err = 100 * (a["frequency_hz"] / b["frequency_hz"][pair] - 1)
                for upto in sorted({min(k, args.modes) for k in (10, 50, 100, 150, args.modes)}):
                    print(f"{name} against ccx, first {upto:4d} modes: frequency difference max "
                          f"{np.abs(err[:upto]).max():.2f} %, median {np.median(np.abs(err[:upto])):.2f} %; MAC of "
                          f"paired modes min {paired[:upto].min():.3f}, under 0.5 for {np.sum(paired[:upto] < 0.5)}")
            print(f"ccx's mode {args.modes} at {b['frequency_hz'][args.modes - 1]:.0f} Hz (it computed "
                  f"{len(b['frequency_hz'])}, so that the top modes have their partners)")
            print(f"speed-up of scipy over ccx S6: {float(b['wall']) / float(results['scipy']['wall']):.0f} x")


if __name__ == "__main__":
    main()
