#include "equidiff/blas_threads.h"

// Declared here rather than through cblas.h, whose location differs between OpenBLAS builds;
// the model links libopenblas directly (BLA_VENDOR OpenBLAS in the top CMakeLists.txt).
extern "C" void openblas_set_num_threads(int num_threads);

namespace equidiff {

void SetBlasThreads(int threads) { openblas_set_num_threads(threads < 1 ? 1 : threads); }

}  // namespace equidiff
