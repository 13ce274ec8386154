"""The thread count of the OpenBLAS that Debian's torch calls for its matrix products.

`torch.set_num_threads` sets torch's own intra-op threads; it does not reach the OpenBLAS that
Debian's python3-torch links (openblas-pthread, mapped twice: as libblas.so.3 and as
libopenblasp, each with its own threads). OpenBLAS starts one thread per core and keeps the
extra ones spinning between products, so a run configured with `"threads": 1` took both cores
of a 2-core machine (measured: its second thread at 100 % of a core, 0.6 of a core in system
time), slowing whatever else ran there. The trainer sets both counts.
"""

import ctypes


def _mapped_openblas_paths():
    """Paths of the shared objects mapped into this process whose path names OpenBLAS."""
    paths = set()
    with open("/proc/self/maps") as maps:
        for line in maps:
            fields = line.split()
            if len(fields) >= 6 and "openblas" in fields[5] and ".so" in fields[5]:
                paths.add(fields[5])
    return sorted(paths)


def set_blas_threads(n):
    """Sets every mapped OpenBLAS to n threads. Returns {path: threads it reports afterwards}
    (empty where no OpenBLAS is loaded, e.g. a torch built against MKL)."""
    counts = {}
    for path in _mapped_openblas_paths():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        if hasattr(lib, "openblas_set_num_threads") and hasattr(lib, "openblas_get_num_threads"):
            lib.openblas_set_num_threads(int(n))
            counts[path] = int(lib.openblas_get_num_threads())
    return counts
