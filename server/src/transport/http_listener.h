// The HTTP listener of the HTTP/JSON API (cpp-httplib): its own address, plaintext, TLS or
// mutual TLS (the gRPC port's --ssl_* files), a bounded body, read and write timeouts, a
// bounded pool of threads, and static files for the browser page. It knows nothing of the
// model: routes are std::function handlers on plain request/response structs, registered
// before it starts (ops/ wires them to api/http_json_service.h).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "transport/tls_options.h"

namespace httplib {
class Server;
}

namespace equidiff::server {

struct HttpRequest {
  std::string method, path, body;
  std::string peer;  // "address:port" of the client
  // A request header's value (case-insensitive name); empty when absent.
  std::function<std::string(const std::string& name)> header;
  // True once the client has closed its side of the connection (checked without reading).
  std::function<bool()> client_gone;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  // When set, the body is streamed instead (chunked): called once, on the listener's thread,
  // with `write`, which returns false once the client is gone; it returns when the stream ends.
  std::function<void(const std::function<bool(std::string_view)>& write)> stream;
};

using HttpHandler = std::function<HttpResponse(const HttpRequest&)>;

struct HttpRoute {
  std::string method;  // "GET" or "POST"
  std::string path;    // exact path
  HttpHandler handler;
};

struct HttpListenerOptions {
  std::string address;                    // HOST:PORT (port 0 picks one)
  std::string flag = "--http_address";    // named in errors
  TlsOptions tls;                         // empty cert: plaintext
  size_t max_body_bytes = 4 << 20;        // larger bodies get 413
  int timeout_seconds = 10;               // read and write timeouts of each connection
  int threads = 16;                       // connections served at once
  std::string web_dir;                    // GET / and /web/...: files from here; empty = none
  // The body of a response the listener makes itself (413, 404, a request it cannot parse).
  std::function<HttpResponse(int status)> error_reply;
};

class HttpListener {
 public:
  // Binds and starts serving `routes` (and the static files).
  static absl::StatusOr<std::unique_ptr<HttpListener>> Start(HttpListenerOptions options, std::vector<HttpRoute> routes);
  ~HttpListener();  // stops and joins

  int port() const { return port_; }

 private:
  HttpListener() = default;
  std::unique_ptr<httplib::Server> http_;
  std::thread thread_;
  int port_ = 0;
};

// The content type of a static file by its extension ("application/octet-stream" if unknown).
std::string ContentTypeFor(std::string_view path);
// The file under `dir` that `relative` (from a URL path, already percent-decoded) names, or an
// error: INVALID_ARGUMENT for a path that could leave `dir` ("..", ".", empty segments,
// backslashes, NUL) or resolves (through links) outside it, NOT_FOUND for no regular file.
absl::StatusOr<std::string> ResolveStaticFile(const std::string& dir, std::string_view relative);

}  // namespace equidiff::server
