#include "api/http_json_service.h"

#include <condition_variable>
#include <deque>
#include <mutex>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/util/json_util.h"
#include "nlohmann/json.hpp"

namespace equidiff::server {
namespace {

using std::chrono::milliseconds;
using std::chrono::system_clock;

constexpr int64_t kMaxTimeoutMs = 24LL * 3600 * 1000;
constexpr auto kPoll = milliseconds(20);  // how often a waiting handler looks for a departed client

absl::Status ToJson(const google::protobuf::Message& m, std::string* out) {
  auto s = google::protobuf::util::MessageToJsonString(m, out);
  if (!s.ok()) return absl::InternalError(absl::StrCat("reply to JSON: ", std::string(s.message())));
  return absl::OkStatus();
}

// The body as a PredictRequest (unknown fields refused) and the deadline from the header.
absl::Status Decode(const HttpCall& call, v1::PredictRequest* request, system_clock::time_point* deadline) {
  *deadline = system_clock::time_point::max();
  const std::string timeout = call.header(HttpJsonService::kTimeoutHeader);
  if (!timeout.empty()) {
    int64_t ms = 0;
    if (!absl::SimpleAtoi(timeout, &ms) || ms < 1 || ms > kMaxTimeoutMs || timeout.find_first_not_of("0123456789") != std::string::npos)
      return absl::InvalidArgumentError(absl::StrCat(HttpJsonService::kTimeoutHeader, " '", timeout,
                                                     "': expected a whole number of milliseconds, 1 to ", kMaxTimeoutMs));
    *deadline = system_clock::now() + milliseconds(ms);
  }
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  auto s = google::protobuf::util::JsonStringToMessage(call.body, request, options);
  if (!s.ok())
    return absl::InvalidArgumentError(absl::StrCat("request body (", call.body.size(), " bytes) is not a valid ",
                                                   v1::PredictRequest::descriptor()->full_name(),
                                                   " in JSON: ", std::string(s.message())));
  return absl::OkStatus();
}

std::string ErrorJson(const absl::Status& s) {
  nlohmann::ordered_json j;
  j["code"] = absl::StatusCodeToString(s.code());
  j["message"] = std::string(s.message());
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// One streamed call: what the compute thread hands over, and the call's log record. The
// record is written when the stream ends, or when the HTTP library drops the stream unread.
struct StreamState {
  std::mutex mu;
  std::condition_variable cv;
  std::deque<v1::PredictStreamResponse> messages;
  int64_t pending_snapshot_bytes = 0;
  bool done = false, gone = false;
  absl::Status status;
};

struct StreamCall {
  const Predictor* predictor;
  std::shared_ptr<Work> work;
  std::shared_ptr<StreamState> state = std::make_shared<StreamState>();
  RequestRecord record;
  std::function<bool()> client_gone;
  bool logged = false;
  void Log(const std::string& code) {
    if (logged) return;
    logged = true;
    Predictor::Describe(*work, &record);
    predictor->Finished(std::move(record), code);
  }
  ~StreamCall() {
    if (!logged) {  // never written: the client went before the headers did
      work->cancelled = true;
      Log("CANCELLED");
    }
  }
  void Run(const std::function<bool(std::string_view)>& write);
};

void StreamCall::Run(const std::function<bool(std::string_view)>& write) {
  StreamState& st = *state;
  std::unique_lock<std::mutex> l(st.mu);
  while (!st.gone) {
    while (!st.messages.empty() && !st.gone) {
      v1::PredictStreamResponse msg = std::move(st.messages.front());
      st.messages.pop_front();
      if (msg.has_snapshot()) st.pending_snapshot_bytes -= static_cast<int64_t>(msg.ByteSizeLong());
      l.unlock();
      std::string json;
      const bool ok = ToJson(msg, &json).ok() && write(absl::StrCat("data: ", json, "\n\n"));
      l.lock();
      if (!ok) st.gone = true;
    }
    if (st.gone || st.done) break;
    if (!st.cv.wait_for(l, kPoll, [&] { return st.done || !st.messages.empty(); })) {
      l.unlock();
      const bool gone = client_gone();
      l.lock();
      if (gone) st.gone = true;
    }
  }
  if (st.gone) {  // the rows leave the batch at its next step; wait for that, to log it
    work->cancelled = true;
    st.messages.clear();
    st.cv.wait(l, [&] { return st.done; });
    l.unlock();
    Log("CANCELLED");
    return;
  }
  const absl::Status status = st.status;
  l.unlock();
  if (!status.ok()) write(absl::StrCat("event: error\ndata: ", ErrorJson(status), "\n\n"));
  Log(absl::StatusCodeToString(status.code()));
}

// A call's last step, the same for both POSTs whether it is answered or refused: the trace
// echoed, the HTTP status put in its record, and the record finished (logged and counted).
HttpReply Finish(const Predictor& predictor, RequestRecord record, const TraceContext& trace, HttpReply reply,
                 const absl::Status& status) {
  reply.headers.emplace_back("traceparent", trace.Header());
  record.http_status = reply.status;
  predictor.Finished(std::move(record), status);
  return reply;
}

}  // namespace

HttpJsonService::HttpJsonService(Predictor* predictor, std::function<v1::ModelInfo()> model_info,
                                 std::function<bool()> healthy)
    : predictor_(predictor), model_info_(std::move(model_info)), healthy_(std::move(healthy)) {}

int HttpJsonService::HttpStatus(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk: return 200;
    case absl::StatusCode::kInvalidArgument: return 400;
    case absl::StatusCode::kResourceExhausted: return 429;
    case absl::StatusCode::kDeadlineExceeded: return 504;
    case absl::StatusCode::kUnavailable: return 503;
    case absl::StatusCode::kCancelled: return 499;
    default: return 500;
  }
}

HttpReply HttpJsonService::ErrorReply(const absl::Status& s) {
  HttpReply r;
  r.status = HttpStatus(s.code());
  r.body = ErrorJson(s);
  return r;
}

HttpReply HttpJsonService::Predict(const HttpCall& call) {
  const TraceContext trace = TraceFromHeader(call.header("traceparent"));
  RequestRecord record = predictor_->Begin("http", "Predict", call.peer, trace);
  auto finish = [&](HttpReply reply, const absl::Status& status) {
    return Finish(*predictor_, std::move(record), trace, std::move(reply), status);
  };
  v1::PredictRequest request;
  system_clock::time_point deadline;
  if (auto s = Decode(call, &request, &deadline); !s.ok()) return finish(ErrorReply(s), s);
  Predictor::Describe(request, &record);
  auto work = predictor_->Prepare(request, deadline);
  if (!work.ok()) return finish(ErrorReply(work.status()), work.status());

  struct Pending {
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
    absl::Status status;
    v1::PredictResponse reply;
  };
  auto pending = std::make_shared<Pending>();
  Predictor::Callbacks cb;
  cb.on_done = [pending](const absl::Status& status, v1::PredictResponse* reply) {
    std::lock_guard<std::mutex> l(pending->mu);
    if (reply) pending->reply.Swap(reply);  // made JSON on the HTTP thread, not the compute one
    pending->status = status;
    pending->done = true;
    pending->cv.notify_all();
  };
  if (auto s = predictor_->Submit(*work, std::move(cb)); !s.ok()) return finish(ErrorReply(s), s);
  absl::Status status;
  {
    std::unique_lock<std::mutex> l(pending->mu);
    bool cancelled = false;
    while (!pending->cv.wait_for(l, kPoll, [&] { return pending->done; })) {
      if (cancelled) continue;
      l.unlock();
      cancelled = call.client_gone();
      l.lock();
      if (cancelled) (*work)->cancelled = true;  // its rows leave the batch at the next step
    }
    status = pending->status;
  }
  Predictor::Describe(**work, &record);
  HttpReply reply;
  if (status.ok()) status = ToJson(pending->reply, &reply.body);
  if (!status.ok()) return finish(ErrorReply(status), status);
  return finish(std::move(reply), status);
}

HttpReply HttpJsonService::PredictStream(const HttpCall& call) {
  const TraceContext trace = TraceFromHeader(call.header("traceparent"));
  RequestRecord record = predictor_->Begin("http", "PredictStream", call.peer, trace);
  auto refuse = [&](const absl::Status& status) {
    return Finish(*predictor_, std::move(record), trace, ErrorReply(status), status);
  };
  v1::PredictRequest request;
  system_clock::time_point deadline;
  if (auto s = Decode(call, &request, &deadline); !s.ok()) return refuse(s);
  Predictor::Describe(request, &record);
  auto work = predictor_->Prepare(request, deadline);
  if (!work.ok()) return refuse(work.status());

  auto sc = std::make_shared<StreamCall>();
  sc->predictor = predictor_;
  sc->work = *work;
  sc->client_gone = call.client_gone;
  std::shared_ptr<StreamState> st = sc->state;
  Metrics* metrics = &predictor_->metrics();
  Predictor::Callbacks cb;
  cb.wants_snapshot = [st, metrics] {
    std::lock_guard<std::mutex> l(st->mu);
    if (st->gone) return false;
    if (st->pending_snapshot_bytes < kMaxPendingSnapshotBytes) return true;
    metrics->StreamSnapshotDropped();
    return false;
  };
  cb.on_snapshot = [st](v1::PredictStreamResponse&& msg) {
    std::lock_guard<std::mutex> l(st->mu);
    st->pending_snapshot_bytes += static_cast<int64_t>(msg.ByteSizeLong());
    st->messages.push_back(std::move(msg));
    st->cv.notify_all();
  };
  cb.on_done = [st](const absl::Status& status, v1::PredictResponse* reply) {
    std::lock_guard<std::mutex> l(st->mu);
    if (reply && !st->gone) {
      v1::PredictStreamResponse msg;
      msg.mutable_result()->Swap(reply);
      st->messages.push_back(std::move(msg));
    }
    st->status = status;
    st->done = true;
    st->cv.notify_all();
  };
  if (auto s = predictor_->Submit(*work, std::move(cb)); !s.ok()) {
    sc->logged = true;  // logged here instead
    return refuse(s);
  }
  record.http_status = 200;
  sc->record = std::move(record);
  HttpReply reply;
  reply.content_type = "text/event-stream";
  reply.headers = {{"traceparent", trace.Header()}, {"Cache-Control", "no-cache"}, {"X-Accel-Buffering", "no"}};
  reply.stream = [sc](const std::function<bool(std::string_view)>& write) { sc->Run(write); };
  return reply;
}

HttpReply HttpJsonService::ModelInfo(const HttpCall& call) {
  const TraceContext trace = TraceFromHeader(call.header("traceparent"));
  RequestRecord record = predictor_->Begin("http", "GetModelInfo", call.peer, trace);
  HttpReply reply;
  absl::Status status = ToJson(model_info_(), &reply.body);
  if (!status.ok()) reply = ErrorReply(status);
  reply.headers.emplace_back("traceparent", trace.Header());
  record.http_status = reply.status;
  predictor_->Finished(std::move(record), status);
  return reply;
}

HttpReply HttpJsonService::Health(const HttpCall&) const {
  HttpReply r;
  const bool up = healthy_();
  r.status = up ? 200 : 503;
  r.content_type = "text/plain";
  r.body = up ? "SERVING\n" : "NOT_SERVING\n";
  return r;
}

}  // namespace equidiff::server
