#include "html_report.h"

#include <algorithm>
#include <cstdlib>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "svg_chart.h"

namespace equidiff::client {
namespace {

using nlohmann::json;

constexpr const char* kStyle =
    "body{font-family:sans-serif;margin:2em;max-width:70em;color:#222}"
    "table{border-collapse:collapse;margin:0.5em 0 1em}"
    "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}"
    "th{background:#f3f3f3}td.k,th.k{text-align:left}"
    "section{border-top:2px solid #888;margin-top:2em}"
    "figure{margin:0.5em 0}figcaption{font-size:90%;color:#555}";

const char* StatusName(int code) {
  static const char* const kNames[] = {"OK", "CANCELLED", "UNKNOWN", "INVALID_ARGUMENT", "DEADLINE_EXCEEDED",
                                       "NOT_FOUND", "ALREADY_EXISTS", "PERMISSION_DENIED", "RESOURCE_EXHAUSTED",
                                       "FAILED_PRECONDITION", "ABORTED", "OUT_OF_RANGE", "UNIMPLEMENTED", "INTERNAL",
                                       "UNAVAILABLE", "DATA_LOSS", "UNAUTHENTICATED"};
  return code >= 0 && code < 17 ? kNames[code] : "?";
}

std::string StatusColour(int code) {
  switch (code) {
    case 0: return "#4c9a2a";
    case 4: return "#e08a00";
    case 8: return "#c2185b";
    case 14: return "#7b1fa2";
    default: return "#607d8b";
  }
}

std::string Text(const json& v, int decimals) {
  if (v.is_string()) return XmlEscape(v.get<std::string>());
  if (v.is_number_integer()) return absl::StrFormat("%d", v.get<int64_t>());
  return absl::StrFormat("%.*f", decimals, v.get<double>());
}

// A value of run `run` (its JSON object `j`) as a table cell tagged with where it came from.
std::string Cell(const json& j, int run, const std::string& pointer, int decimals = 1) {
  return absl::StrFormat("<td data-run=\"%d\" data-json=\"%s\">%s</td>", run, XmlEscape(pointer),
                         Text(j.at(json::json_pointer(pointer)), decimals));
}

std::string Row(const std::string& key, const std::string& cells) {
  return absl::StrCat("<tr><td class=\"k\">", XmlEscape(key), "</td>", cells, "</tr>\n");
}

std::string Figure(const std::string& svg, const std::string& caption) {
  return absl::StrCat("<figure>", svg, "<figcaption>", XmlEscape(caption), "</figcaption></figure>\n");
}

bool OpenLoop(const json& j) { return j["settings"]["rate"].get<double>() > 0; }

std::string RunTitle(const json& j) {
  return OpenLoop(j) ? absl::StrFormat("open loop, %g requests/s", j["settings"]["rate"].get<double>())
                     : absl::StrFormat("closed loop, %d in flight", j["settings"]["concurrency"].get<int>());
}

std::string SettingsTable(const json& j, int run) {
  std::string s = "<table><tr><th class=\"k\">setting</th><th>value</th></tr>\n";
  s += Row("server address(es)", Cell(j, run, "/settings/address"));
  s += Row("mode", Cell(j, run, "/settings/mode"));
  s += OpenLoop(j) ? Row("arrival rate, requests/s", Cell(j, run, "/settings/rate", 2))
                   : Row("requests in flight", Cell(j, run, "/settings/concurrency"));
  s += Row("measured, s", Cell(j, run, "/settings/duration_s", 1));
  s += Row("warm-up, s", Cell(j, run, "/settings/warmup_s", 1));
  s += Row("deadline per request, s", Cell(j, run, "/settings/deadline_s", 1));
  s += Row("distinct scenes", Cell(j, run, "/settings/scenes"));
  s += Row("samples per target", Cell(j, run, "/settings/samples_per_target"));
  s += Row("sampler", Cell(j, run, "/settings/sampler"));
  if (j["settings"]["sampler"] == "ddim") s += Row("DDIM steps", Cell(j, run, "/settings/ddim_steps"));
  return s + "</table>\n";
}

std::string CountsTable(const json& j, int run) {
  std::string s = "<table><tr><th class=\"k\">count</th><th>value</th></tr>\n";
  s += Row("sent in the window", Cell(j, run, "/sent"));
  s += Row("completed", Cell(j, run, "/completed"));
  s += Row("OK", Cell(j, run, "/ok"));
  s += Row("errors", Cell(j, run, "/errors"));
  s += Row("window, s", Cell(j, run, "/window_s", 1));
  s += Row("requests/s", Cell(j, run, "/requests_per_s", 2));
  s += Row("samples/s", Cell(j, run, "/samples_per_s", 1));
  s += "</table>\n<table><tr><th class=\"k\">status code</th><th>calls</th></tr>\n";
  for (const auto& [code, n] : j["by_status_code"].items())
    s += Row(absl::StrFormat("%s %s", code, StatusName(std::atoi(code.c_str()))), Cell(j, run, "/by_status_code/" + code));
  return s + "</table>\n";
}

std::string LatencyTable(const json& j, int run) {
  std::string head = "<tr>", cells = "<tr>";
  for (const char* k : {"min", "avg", "p50", "p90", "p95", "p99", "max"}) {
    absl::StrAppend(&head, "<th>", k, "</th>");
    absl::StrAppend(&cells, Cell(j, run, absl::StrCat("/latency_ms/", k)));
  }
  return absl::StrCat("<table>", head, "</tr>\n", cells, "</tr></table>\n");
}

std::string HistogramFigure(const json& j, int run) {
  const auto& edges = j["latency_histogram"]["edges_ms"];
  const auto& counts = j["latency_histogram"]["counts"];
  if (counts.empty()) return "<p>No successful calls: no latency histogram.</p>\n";
  int64_t top = 0;
  for (const auto& c : counts) top = std::max(top, c.get<int64_t>());
  SvgChart chart(edges.front().get<double>(), edges.back().get<double>(), top * 1.15, "latency of OK calls, ms", "calls");
  std::string table = "<table><tr><th>from ms</th><th>to ms</th><th>calls</th></tr>\n";
  for (size_t b = 0; b < counts.size(); ++b) {
    const double lo = edges[b].get<double>(), hi = edges[b + 1].get<double>();
    const int64_t n = counts[b].get<int64_t>();
    chart.Bar(lo, hi, 0, static_cast<double>(n), "#3f7fbf",
              absl::StrFormat("class=\"bin\" data-run=\"%d\" data-bin=\"%d\" data-value=\"%d\"", run, b, n),
              absl::StrFormat("%.1f - %.1f ms: %d calls", lo, hi, n));
    absl::StrAppend(&table, "<tr>", Cell(j, run, absl::StrFormat("/latency_histogram/edges_ms/%d", b)),
                    Cell(j, run, absl::StrFormat("/latency_histogram/edges_ms/%d", b + 1)),
                    Cell(j, run, absl::StrFormat("/latency_histogram/counts/%d", b)), "</tr>\n");
  }
  for (const char* k : {"p50", "p90", "p99"}) chart.Marker(j["latency_ms"][k].get<double>(), k, "#b00");
  return Figure(chart.Render(), "Latency histogram of the OK calls, with p50, p90 and p99 marked.") +
         "<details><summary>histogram bins</summary>" + table + "</table></details>\n";
}

std::string TimelineFigure(const json& j, int run) {
  const auto& tl = j["timeline"];
  const double bucket_s = tl["bucket_s"].get<double>();
  const int buckets = tl["buckets"].get<int>();
  std::vector<double> total(buckets, 0);
  for (const auto& [code, row] : tl["by_status_code"].items())
    for (int b = 0; b < buckets; ++b) total[b] += row[b].get<double>() / bucket_s;
  const double top = total.empty() ? 1 : *std::max_element(total.begin(), total.end());
  SvgChart chart(0, buckets * bucket_s, top * 1.2, "seconds into the measured window (by completion)", "calls/s");
  std::vector<double> base(buckets, 0);
  std::vector<std::pair<std::string, std::string>> legend;
  std::string head = "<tr><th>from s</th>", rows;
  for (const auto& [code, row] : tl["by_status_code"].items()) {
    const int c = std::atoi(code.c_str());
    legend.push_back({absl::StrFormat("%s (%d)", StatusName(c), c), StatusColour(c)});
    absl::StrAppend(&head, "<th>", StatusName(c), "</th>");
    for (int b = 0; b < buckets; ++b) {
      const int64_t n = row[b].get<int64_t>();
      if (n == 0) continue;
      chart.Bar(b * bucket_s, (b + 1) * bucket_s, base[b], base[b] + n / bucket_s, StatusColour(c),
                absl::StrFormat("class=\"tick\" data-run=\"%d\" data-code=\"%d\" data-bucket=\"%d\" data-value=\"%d\"", run, c,
                                b, n),
                absl::StrFormat("%.1f - %.1f s: %d %s", b * bucket_s, (b + 1) * bucket_s, n, StatusName(c)));
      base[b] += n / bucket_s;
    }
  }
  chart.Marker(j["window_s"].get<double>(), "window end", "#444");
  chart.Legend(legend);
  for (int b = 0; b < buckets; ++b) {
    absl::StrAppend(&rows, "<tr><td>", absl::StrFormat("%.1f", b * bucket_s), "</td>");
    for (const auto& [code, row] : tl["by_status_code"].items())
      absl::StrAppend(&rows, Cell(j, run, absl::StrFormat("/timeline/by_status_code/%s/%d", code, b)));
    rows += "</tr>\n";
  }
  return Figure(chart.Render(),
                absl::StrFormat("Completions per second by status code, in %.2f s buckets (calls sent in the window; "
                                "those finishing after it are shown past its end).",
                                bucket_s)) +
         "<details><summary>calls per bucket</summary><table>" + head + "</tr>\n" + rows + "</table></details>\n";
}

std::string SplitFigure(const json& j, int run) {
  const auto& ms = j["server_ms"];
  const char* parts[] = {"queue", "context", "diffusion"};
  const char* colours[] = {"#e08a00", "#3f7fbf", "#4c9a2a"};
  double total = 0;
  for (const char* p : parts) total += ms[p].get<double>();
  SvgChart chart(0, 1.15 * std::max(total, j["latency_ms"]["avg"].get<double>()), 1, "mean ms per OK call", "", 640, 120);
  std::vector<std::pair<std::string, std::string>> legend;
  std::string cells;
  double x = 0;
  for (int k = 0; k < 3; ++k) {
    const double v = ms[parts[k]].get<double>();
    chart.Bar(x, x + v, 0.2, 0.8, colours[k],
              absl::StrFormat("class=\"split\" data-run=\"%d\" data-part=\"%s\" data-value=\"%.6f\"", run, parts[k], v),
              absl::StrFormat("%s: %.1f ms", parts[k], v));
    x += v;
    legend.push_back({parts[k], colours[k]});
    cells += Cell(j, run, absl::StrCat("/server_ms/", parts[k]));
  }
  chart.Marker(j["latency_ms"]["avg"].get<double>(), "client avg", "#b00");
  chart.Legend(legend);
  return Figure(chart.Render(),
                "Where a call's time goes on the server (means over the OK replies' timings): waiting in the queue, "
                "encoding the context, running the reverse diffusion; the marker is the mean latency the client saw.") +
         "<table><tr><th>queue ms</th><th>context ms</th><th>diffusion ms</th><th>client avg ms</th></tr><tr>" + cells +
         Cell(j, run, "/latency_ms/avg") + "</tr></table>\n";
}

std::string RunSection(const json& j, int run) {
  return absl::StrCat("<section id=\"run-", run, "\"><h2>Run ", run + 1, ": ", XmlEscape(RunTitle(j)), "</h2>\n",
                      "<h3>Settings</h3>\n", SettingsTable(j, run), "<h3>Calls and throughput</h3>\n", CountsTable(j, run),
                      "<h3>Latency, ms</h3>\n", LatencyTable(j, run), HistogramFigure(j, run),
                      "<h3>Throughput and status codes over time</h3>\n", TimelineFigure(j, run),
                      "<h3>Server-side split</h3>\n", SplitFigure(j, run), "</section>\n");
}

// With several runs (a sweep): one row each, and throughput and latency against the level.
std::string SweepSection(const json& runs) {
  const bool open = OpenLoop(runs[0]);
  const std::string level = open ? "/settings/rate" : "/settings/concurrency";
  std::string table = absl::StrFormat(
      "<table><tr><th>%s</th><th>requests/s</th><th>samples/s</th><th>p50 ms</th><th>p90 ms</th><th>p99 ms</th>"
      "<th>errors</th></tr>\n",
      open ? "requests/s offered" : "in flight");
  double x_lo = 1e300, x_hi = -1e300, rps_hi = 0, lat_hi = 0;
  std::vector<std::pair<double, double>> rps, p50, p99;
  for (size_t i = 0; i < runs.size(); ++i) {
    const json& j = runs[i];
    const int r = static_cast<int>(i);
    absl::StrAppend(&table, "<tr>", Cell(j, r, level, 2), Cell(j, r, "/requests_per_s", 2), Cell(j, r, "/samples_per_s"),
                    Cell(j, r, "/latency_ms/p50"), Cell(j, r, "/latency_ms/p90"), Cell(j, r, "/latency_ms/p99"),
                    Cell(j, r, "/errors"), "</tr>\n");
    const double x = j.at(json::json_pointer(level)).get<double>();
    x_lo = std::min(x_lo, x), x_hi = std::max(x_hi, x);
    rps.push_back({x, j["requests_per_s"].get<double>()});
    p50.push_back({x, j["latency_ms"]["p50"].get<double>()});
    p99.push_back({x, j["latency_ms"]["p99"].get<double>()});
    rps_hi = std::max(rps_hi, rps.back().second);
    lat_hi = std::max(lat_hi, p99.back().second);
  }
  const std::string x_label = open ? "offered requests/s" : "requests in flight";
  SvgChart throughput(x_lo, x_hi, rps_hi * 1.2, x_label, "requests/s", 420, 240);
  SvgChart latency(x_lo, x_hi, lat_hi * 1.2, x_label, "ms", 420, 240);
  throughput.Line(rps, "#3f7fbf");
  latency.Line(p50, "#4c9a2a");
  latency.Line(p99, "#b00");
  for (size_t i = 0; i < runs.size(); ++i) {
    throughput.Dot(rps[i].first, rps[i].second, "#3f7fbf", "", absl::StrFormat("%.2f requests/s", rps[i].second));
    latency.Dot(p50[i].first, p50[i].second, "#4c9a2a", "", absl::StrFormat("p50 %.1f ms", p50[i].second));
    latency.Dot(p99[i].first, p99[i].second, "#b00", "", absl::StrFormat("p99 %.1f ms", p99[i].second));
  }
  latency.Legend({{"p50", "#4c9a2a"}, {"p99", "#b00"}});
  return absl::StrCat("<section id=\"sweep\"><h2>Sweep</h2>\n", table, "</table>\n",
                      Figure(throughput.Render() + latency.Render(), "Throughput and latency percentiles per level."),
                      "</section>\n");
}

}  // namespace

std::string RenderLoadHtml(const json& runs) {
  std::string page = absl::StrCat(
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"/><title>EquiDiff load test</title><style>", kStyle,
      "</style></head>\n<body>\n<h1>EquiDiff load test</h1>\n");
  if (!runs.is_array() || runs.empty()) return page + "<p>No runs.</p>\n</body></html>\n";
  absl::StrAppend(&page, "<p>", runs.size(), runs.size() == 1 ? " run" : " runs", " against <code>",
                  XmlEscape(runs[0]["settings"]["address"].get<std::string>()),
                  "</code>. Latencies are the client's (send to reply); the split is the server's own timing. Every "
                  "number here is also in the JSON report (--json_out).</p>\n");
  if (runs.size() > 1) page += SweepSection(runs);
  for (size_t i = 0; i < runs.size(); ++i) page += RunSection(runs[i], static_cast<int>(i));
  return page + "</body></html>\n";
}

}  // namespace equidiff::client
