# The thread pool that splits one diffusion step's rows across cores (DiffusionBatch's
# step_threads): the only threads below the server.
add_library(equidiff_worker_pool src/worker_pool.cc)
target_include_directories(equidiff_worker_pool PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
find_package(Threads REQUIRED)
target_link_libraries(equidiff_worker_pool PUBLIC Threads::Threads)
target_compile_options(equidiff_worker_pool PRIVATE -Wall -Wextra)

# The statistics of sampled trajectories (stats.h: mean, covariance, ellipses, percentiles), the
# track headings every frame is built from (track_heading.h), and
# the plain types they use (Point, Scene: header-only): what the client needs of the model, so
# the client library links this alone, not the engine.
add_library(equidiff_stats src/stats.cc src/track_heading.cc)
target_include_directories(equidiff_stats PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(equidiff_stats PUBLIC absl::status absl::statusor)
target_compile_options(equidiff_stats PRIVATE -Wall -Wextra)

# The model library: pure math and file loading, no gRPC; it starts no threads of its own
# (a DiffusionBatch with step_threads > 1 uses equidiff_worker_pool's).
add_library(equidiff_model
  src/config.cc
  src/safetensors.cc
  src/model_params.cc
  src/scene.cc
  src/scene_frame.cc
  src/encoder.cc
  src/denoiser.cc
  src/gemm.cc
  src/gemm_avx512.cc
  src/gemm_avx2.cc
  src/attention_kernels.cc
  src/vn_kernels.cc
  src/kernel_isa.cc
  src/gemm_bf16.cc
  src/gemm_int8.cc
  src/precision.cc
  src/schedule.cc
  src/noise.cc
  src/noise_frame.cc
  src/diffusion_batch.cc
  src/engine.cc
  src/calibration.cc
  src/blas_threads.cc
  src/file_sha256.cc
)
target_include_directories(equidiff_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# EIGEN_USE_BLAS: Eigen hands its large float products outside the diffusion loop and the GRU
# (GAT, memory tokens, load-time tables) to OpenBLAS; the loop and the GRU use the fixed-order
# kernel of gemm.h, so a result does not depend on what else is in the product.
target_compile_definitions(equidiff_model PUBLIC EIGEN_USE_BLAS)
target_link_libraries(equidiff_model
  PUBLIC equidiff_worker_pool equidiff_stats Eigen3::Eigen absl::status absl::statusor absl::strings ${BLAS_LIBRARIES}
  PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto spdlog::spdlog)
target_compile_options(equidiff_model PRIVATE -Wall -Wextra)
# The vector-neuron kernels take square roots of sums that are never negative (>= eps^2): without
# errno to set, GCC emits vector square roots instead of a libm call per lane.
set_source_files_properties(src/vn_kernels.cc PROPERTIES COMPILE_OPTIONS -fno-math-errno)
