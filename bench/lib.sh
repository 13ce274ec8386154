# Shared by the server benchmarks (latency_bench.sh, soak.sh, server_bench.sh); sourced, not run.

# start_server BUILD PORT [server flags...]: starts BUILD's equidiff_server on 127.0.0.1:PORT in the
# background, sets $srv to its pid, and returns once its health check answers (fails after 10 s).
start_server() {
  local build=$1 port=$2
  shift 2
  "./$build/server/equidiff_server" --address "127.0.0.1:$port" "$@" &
  srv=$!
  for _ in $(seq 1 100); do
    "./$build/client/equidiff_client" health --address "127.0.0.1:$port" >/dev/null 2>&1 && return 0
    sleep 0.1
  done
  echo "the server on 127.0.0.1:$port did not answer its health check within 10 s" >&2
  return 1
}
