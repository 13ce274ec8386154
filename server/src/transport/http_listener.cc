#include "transport/http_listener.h"

#include <dirent.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "httplib.h"
#include "transport/listen_address.h"

namespace equidiff::server {
namespace {

// As the metrics endpoint: SO_REUSEADDR only, so a second server cannot share the port.
void ReuseAddressOnly(int sock) {
  const int yes = 1;
  setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  setsockopt(sock, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
}

std::string NumericHost(const sockaddr_storage& a, socklen_t len, int* port) {
  char host[NI_MAXHOST], serv[NI_MAXSERV];
  if (getnameinfo(reinterpret_cast<const sockaddr*>(&a), len, host, sizeof(host), serv, sizeof(serv),
                  NI_NUMERICHOST | NI_NUMERICSERV) != 0)
    return "";
  *port = std::atoi(serv);
  return host;
}

// cpp-httplib 0.11 does not hand a handler its connection. Under TLS the SSL object names the
// descriptor; in plaintext it is the one socket whose two ends are the request's addresses
// (unique while the handler runs, since the connection stays open until it returns).
int FindConnection(const httplib::Request& req) {
  if (req.ssl) return SSL_get_fd(req.ssl);
  DIR* d = opendir("/proc/self/fd");
  if (!d) return -1;
  int found = -1;
  while (dirent* e = readdir(d)) {
    const int fd = std::atoi(e->d_name);
    if (fd <= 2 || fd == dirfd(d)) continue;
    sockaddr_storage peer{}, local{};
    socklen_t pl = sizeof(peer), ll = sizeof(local);
    if (getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &pl) != 0) continue;
    if (getsockname(fd, reinterpret_cast<sockaddr*>(&local), &ll) != 0) continue;
    int pport = -1, lport = -1;
    const std::string phost = NumericHost(peer, pl, &pport), lhost = NumericHost(local, ll, &lport);
    if (pport == req.remote_port && lport == req.local_port && phost == req.remote_addr && lhost == req.local_addr) {
      found = fd;
      break;
    }
  }
  closedir(d);
  return found;
}

// The client closed (or reset) its side: a FIN or an error, seen without consuming any byte.
bool PeerClosed(int fd) {
  if (fd < 0) return false;
  pollfd p{fd, POLLIN | POLLRDHUP, 0};
  if (poll(&p, 1, 0) <= 0) return false;
  if (p.revents & (POLLRDHUP | POLLHUP | POLLERR | POLLNVAL)) return true;
  char c;
  return (p.revents & POLLIN) && recv(fd, &c, 1, MSG_PEEK | MSG_DONTWAIT) == 0;
}

HttpRequest ToRequest(const httplib::Request& req) {
  HttpRequest r;
  r.method = req.method;
  r.path = req.path;
  r.body = req.body;
  r.peer = absl::StrCat(absl::StrContains(req.remote_addr, ':') ? "[" + req.remote_addr + "]" : req.remote_addr, ":",
                        req.remote_port);
  r.header = [&req](const std::string& name) { return req.get_header_value(name); };
  r.client_gone = [&req, fd = -2]() mutable {
    if (fd == -2) fd = FindConnection(req);
    return PeerClosed(fd);
  };
  return r;
}

void Apply(HttpResponse out, httplib::Response& res) {
  res.status = out.status;
  for (auto& [k, v] : out.headers) res.set_header(k.c_str(), v);
  if (!out.stream) {
    res.set_content(std::move(out.body), out.content_type.c_str());
    return;
  }
  res.set_chunked_content_provider(out.content_type.c_str(),
                                   [stream = std::move(out.stream)](size_t, httplib::DataSink& sink) {
                                     bool ok = true;
                                     stream([&](std::string_view chunk) {
                                       ok = ok && sink.write(chunk.data(), chunk.size());
                                       return ok;
                                     });
                                     if (ok) sink.done();
                                     return ok;
                                   });
}

absl::Status WhyBindFailed(const HostPort& hp, const std::string& flag) {
  auto fd = BindListener(hp, flag);
  if (!fd.ok()) return fd.status();
  close(*fd);
  return absl::UnavailableError(absl::StrCat(flag, " ", hp.host, ":", hp.port, ": cannot listen"));
}

void ServeStatic(const std::string& dir, std::string_view relative, httplib::Response& res) {
  auto file = ResolveStaticFile(dir, relative);
  if (!file.ok()) {
    res.status = absl::IsNotFound(file.status()) ? 404 : 400;
    res.set_content(std::string(file.status().message()) + "\n", "text/plain");
    return;
  }
  std::ifstream in(*file, std::ios::binary);
  std::ostringstream body;
  body << in.rdbuf();
  res.set_content(body.str(), ContentTypeFor(*file).c_str());
}

}  // namespace

std::string ContentTypeFor(std::string_view path) {
  static const std::pair<const char*, const char*> kTypes[] = {
      {".html", "text/html; charset=utf-8"}, {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"}, {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"}, {".json", "application/json"},
      {".svg", "image/svg+xml"}, {".png", "image/png"}, {".jpg", "image/jpeg"}, {".jpeg", "image/jpeg"},
      {".gif", "image/gif"}, {".ico", "image/x-icon"}, {".txt", "text/plain; charset=utf-8"},
      {".map", "application/json"}, {".wasm", "application/wasm"}, {".woff2", "font/woff2"},
  };
  for (const auto& [ext, type] : kTypes)
    if (absl::EndsWithIgnoreCase(absl::string_view(path.data(), path.size()), ext)) return type;
  return "application/octet-stream";
}

absl::StatusOr<std::string> ResolveStaticFile(const std::string& dir, std::string_view rel) {
  absl::string_view relative(rel.data(), rel.size());
  if (relative.empty()) relative = "index.html";
  for (absl::string_view seg : absl::StrSplit(relative, '/'))
    if (seg.empty() || seg == "." || seg == ".." || absl::StrContains(seg, '\\') || absl::StrContains(seg, '\0'))
      return absl::InvalidArgumentError("bad path");
  char root[PATH_MAX], file[PATH_MAX];
  if (!realpath(dir.c_str(), root)) return absl::NotFoundError("not found");
  const std::string joined = absl::StrCat(root, "/", relative);
  if (!realpath(joined.c_str(), file)) return absl::NotFoundError("not found");
  if (!absl::StartsWith(file, absl::StrCat(root, "/"))) return absl::InvalidArgumentError("bad path");
  struct stat st {};
  if (stat(file, &st) != 0 || !S_ISREG(st.st_mode)) return absl::NotFoundError("not found");
  return std::string(file);
}

absl::StatusOr<std::unique_ptr<HttpListener>> HttpListener::Start(HttpListenerOptions o, std::vector<HttpRoute> routes) {
  auto hp = ParseHostPort(o.address, o.flag);
  if (!hp.ok()) return hp.status();
  std::unique_ptr<HttpListener> l(new HttpListener());
  if (o.tls.cert_file.empty()) {
    l->http_ = std::make_unique<httplib::Server>();
  } else {
    auto ssl = std::make_unique<httplib::SSLServer>(o.tls.cert_file.c_str(), o.tls.key_file.c_str(),
                                                    o.tls.client_ca_file.empty() ? nullptr : o.tls.client_ca_file.c_str());
    if (!ssl->is_valid())
      return absl::InvalidArgumentError(absl::StrCat(o.flag, ": cannot set up TLS with --ssl_cert ", o.tls.cert_file,
                                                     " --ssl_key ", o.tls.key_file,
                                                     o.tls.client_ca_file.empty() ? "" : " --ssl_client_ca ",
                                                     o.tls.client_ca_file));
    l->http_ = std::move(ssl);
  }
  httplib::Server& http = *l->http_;
  http.set_socket_options(ReuseAddressOnly);
  const int threads = std::max(1, o.threads);
  http.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  http.set_read_timeout(o.timeout_seconds, 0);
  http.set_write_timeout(o.timeout_seconds, 0);
  // An idle kept-alive connection (or one whose body never came) holds a thread no longer either.
  http.set_keep_alive_timeout(std::min(5, o.timeout_seconds));
  http.set_payload_max_length(o.max_body_bytes);
  for (auto& route : routes) {
    httplib::Server::Handler h = [handler = std::move(route.handler)](const httplib::Request& req,
                                                                      httplib::Response& res) {
      Apply(handler(ToRequest(req)), res);
    };
    if (route.method == "GET") http.Get(route.path, std::move(h));
    else http.Post(route.path, std::move(h));
  }
  if (!o.web_dir.empty()) {
    http.Get("/", [dir = o.web_dir](const httplib::Request&, httplib::Response& res) { ServeStatic(dir, "", res); });
    http.Get("/web/(.*)", [dir = o.web_dir](const httplib::Request& req, httplib::Response& res) {
      ServeStatic(dir, std::string_view(req.path).substr(5), res);
    });
  }
  if (o.error_reply)
    http.set_error_handler(httplib::Server::HandlerWithResponse([error_reply = o.error_reply](const httplib::Request&,
                                                                                            httplib::Response& res) {
      if (!res.body.empty() || res.content_provider_) return httplib::Server::HandlerResponse::Unhandled;
      HttpResponse out = error_reply(res.status);
      out.status = res.status;
      Apply(std::move(out), res);
      return httplib::Server::HandlerResponse::Handled;
    }));
  l->port_ = hp->port == 0 ? http.bind_to_any_port(hp->host) : (http.bind_to_port(hp->host, hp->port) ? hp->port : -1);
  if (l->port_ <= 0) return WhyBindFailed(*hp, o.flag);
  l->thread_ = std::thread([h = l->http_.get()] { h->listen_after_bind(); });
  // stop() does nothing until the listen loop runs (as in ops/http_endpoint.cc).
  for (int i = 0; i < 5000 && !http.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return l;
}

HttpListener::~HttpListener() {
  if (thread_.joinable()) {
    http_->stop();
    thread_.join();
  }
}

}  // namespace equidiff::server
