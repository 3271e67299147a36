"""
Benchmark: modal extraction (50 modes) of generated 3-D lattices and loading the cached file.

Each measurement runs in its own child process, so that its peak resident memory
(ru_maxrss, which sees SuperLU's and ARPACK's C allocations, unlike tracemalloc) belongs
to that step alone, and under an address-space limit, so that a run too big for the
machine fails instead of exhausting it. Per size: (1) generate the lattice and write it as
an FE-matrix folder (.npz); (2) `load_model(folder?max_modes=50&cutoff_hz=inf)`: read,
extract by shift-invert eigsh, write the cache; (3) the same call again in a fresh
process: the cached modal file is read. Times are of the `load_model` call alone (the
package's import time is reported beside them). Growth exponents are log-log slopes between sizes.

    .venv/bin/python bench/bench_models.py                       # 1e4, 1e5, the largest
    .venv/bin/python bench/bench_models.py --sizes 1e4 --largest 0   # quick

The largest size is chosen from the 1e4 -> 1e5 memory fit so that extraction is predicted
to take at most --budget-gib (default 8 GiB: a third of the shared 24 GiB machine; 20 runs
the largest that fits this machine); the size at which 90 % of 24 GiB would be reached is
extrapolated and printed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GIB = 1024**3
MACHINE_GIB = 24
SHAPE = 'panel'


def _child(step: str, folder: str, dof: int) -> dict:
    """Run one step in this (child) process; return its figures."""
    start = time.perf_counter()
    if step == 'generate':
        from randvib_ros.core.lattice import boom_dimensions, lattice_truss, panel_dimensions
        from randvib_ros.core.truss import assemble_truss
        from randvib_ros.io.fe_files import write_fe_model

        shape = os.environ.get('BENCH_SHAPE', 'panel')
        dims = panel_dimensions(dof) if shape == 'panel' else boom_dimensions(dof)
        fe = assemble_truss(lattice_truss(*dims))
        write_fe_model(fe, folder, 'npz')
        out = {'dims': dims, 'dof': len(fe.dof_node_ids),
               'free_dof': int((~fe.grounded).sum()), 'nnz_k': int(fe.stiffness.nnz)}
    else:
        import warnings

        from randvib_ros.io import models

        imported = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            model = models.load_model(folder + '?max_modes=50&cutoff_hz=inf')
        out = {'modes': model.mode_count, 'f1_hz': float(model.frequencies_hz[0]),
               'f50_hz': float(model.frequencies_hz[-1]),
               'method': model.provenance.get('method'),
               'captured': _captured(model.provenance.get('completeness')),
               'import_seconds': imported - start}
        start = imported
    out['seconds'] = time.perf_counter() - start
    out['peak_rss_gib'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GIB
    return out


def _captured(completeness: dict | None) -> list | None:
    """Captured fraction of the reachable mass per axis [-] (None for an axis not there)."""
    if not completeness:
        return None
    from randvib_ros.core.extraction import Completeness

    return [None if math.isnan(v) else float(v)
            for v in Completeness.from_dict(completeness).fraction]


def _run(step: str, folder: str, dof: int, cache: str, limit_gib: float) -> dict:
    def limit():
        cap = int(limit_gib * GIB)
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    env = {**os.environ, 'PYTHONPATH': ROOT, 'RANDVIB_CACHE_DIR': cache, 'BENCH_SHAPE': SHAPE}
    proc = subprocess.run([sys.executable, __file__, '--child', step, folder, str(dof)],
                          capture_output=True, text=True, env=env, preexec_fn=limit,
                          timeout=3600)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ['(no output)'])[-1]
        return {'failed': tail}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _slope(x0, y0, x1, y1) -> float:
    return math.log(y1 / y0) / math.log(x1 / x0)


def _machine() -> dict:
    cpu = platform.processor()
    try:
        with open('/proc/cpuinfo') as stream:
            cpu = next(line.split(':', 1)[1].strip() for line in stream
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    import numpy
    import scipy

    return {'cpu': cpu, 'cores': os.cpu_count(), 'memory_gib': MACHINE_GIB,
            'load_average_1min': round(os.getloadavg()[0], 2),
            'python': platform.python_version(), 'numpy': numpy.__version__,
            'scipy': scipy.__version__}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--sizes', default='1e4,1e5', help='DOF counts, comma list')
    parser.add_argument('--largest', type=float, default=-1,
                        help='DOF of the largest run: -1 chooses from --budget-gib, 0 skips')
    parser.add_argument('--budget-gib', type=float, default=8.0,
                        help='predicted peak memory of the largest run [GiB]')
    parser.add_argument('--shape', default='panel', choices=('panel', 'boom'),
                        help='panel: 3 node layers, 2:1 planform, grows in x and y; boom: 8 x 8 '
                             'node section, grows in x')
    parser.add_argument('--json', help='write the figures to this file')
    parser.add_argument('--child', nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        step, folder, dof = args.child
        print(json.dumps(_child(step, folder, int(dof))))
        return 0

    global SHAPE
    SHAPE = args.shape
    sizes = [int(float(s)) for s in args.sizes.split(',')]
    rows = []
    with tempfile.TemporaryDirectory(prefix='bench_models_') as work:
        def measure(dof, limit_gib):
            folder = os.path.join(work, f'lattice_{dof}')
            cache = os.path.join(work, f'cache_{dof}')
            row = {'target_dof': dof}
            row['generate'] = _run('generate', folder, dof, cache, limit_gib)
            row['extract'] = _run('extract', folder, dof, cache, limit_gib)
            row['cached'] = _run('cached', folder, dof, cache, limit_gib)
            rows.append(row)
            _print_row(row)
            return row

        print(f'machine: {json.dumps(_machine())}; lattice shape: {SHAPE}')
        for dof in sizes:
            measure(dof, MACHINE_GIB / 2)
        ok = [r for r in rows if 'failed' not in r['extract']]
        largest = args.largest
        if largest < 0 and len(ok) >= 2:
            a, b = ok[0], ok[-1]
            mem = _slope(a['generate']['dof'], a['extract']['peak_rss_gib'],
                         b['generate']['dof'], b['extract']['peak_rss_gib'])
            scale = b['generate']['dof']
            largest = scale * (args.budget_gib / b['extract']['peak_rss_gib']) ** (1 / mem)
            at_24 = scale * (MACHINE_GIB * 0.9 / b['extract']['peak_rss_gib']) ** (1 / mem)
            print(f'memory grows as DOF^{mem:.2f}: {args.budget_gib:g} GiB at about '
                  f'{largest:.3g} DOF; 90 % of {MACHINE_GIB} GiB at about {at_24:.3g} DOF '
                  '(extrapolated, not run)')
        if largest > 0:                  # never more than the machine has: fail, not swap
            measure(int(largest), min(args.budget_gib * 1.5 + 2, MACHINE_GIB * 0.95))
    growth = _growth(rows)
    _print_summary(growth)
    if args.json:
        with open(args.json, 'w') as stream:
            json.dump({'machine': _machine(), 'shape': SHAPE, 'rows': rows, 'growth': growth},
                      stream, indent=1)
    return 0


def _print_row(row) -> None:
    g, e, c = row['generate'], row['extract'], row['cached']
    if 'failed' in e or 'failed' in g or 'failed' in c:
        reason = g.get('failed') or e.get('failed') or c.get('failed')
        print(f'{row["target_dof"]:>9}: failed: {reason}')
        return
    print(f'{g["dof"]:>9} DOF {tuple(g["dims"])}: extraction {e["seconds"]:8.2f} s, peak '
          f'{e["peak_rss_gib"]:6.2f} GiB ({e["modes"]} modes, {e["f1_hz"]:.3g}-{e["f50_hz"]:.3g}'
          f' Hz); cached load {c["seconds"] * 1e3:7.1f} ms, peak {c["peak_rss_gib"]:5.2f} GiB; '
          f'ratio {e["seconds"] / c["seconds"]:7.0f}x', flush=True)


def _growth(rows) -> list[dict]:
    """Log-log slopes between consecutive sizes, and from the first size to the last."""
    ok = [r for r in rows if all('failed' not in r[k] for k in ('generate', 'extract', 'cached'))]
    pairs = list(zip(ok, ok[1:])) + ([(ok[0], ok[-1])] if len(ok) > 2 else [])
    growth = []
    for a, b in pairs:
        n0, n1 = a['generate']['dof'], b['generate']['dof']
        growth.append({
            'from_dof': n0, 'to_dof': n1,
            'extraction_time': _slope(n0, a['extract']['seconds'], n1, b['extract']['seconds']),
            'extraction_memory': _slope(n0, a['extract']['peak_rss_gib'],
                                        n1, b['extract']['peak_rss_gib']),
            'cached_load_time': _slope(n0, a['cached']['seconds'], n1, b['cached']['seconds'])})
    return growth


def _print_summary(growth) -> None:
    for g in growth:
        print(f'{g["from_dof"]} -> {g["to_dof"]} DOF: extraction time ~ DOF^'
              f'{g["extraction_time"]:.2f}, memory ~ DOF^{g["extraction_memory"]:.2f}; '
              f'cached load time ~ DOF^{g["cached_load_time"]:.2f}')


if __name__ == '__main__':
    sys.exit(main())
