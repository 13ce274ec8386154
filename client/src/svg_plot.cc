#include "svg_plot.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace equidiff::client {
namespace {

struct View {
  Point origin;
  double c = 1, s = 0;  // rotation taking the heading to +x
  double scale = 4;     // pixels per metre
  double ox = 0, oy = 0;
  Point Map(Point p) const {
    const double dx = p.x - origin.x, dy = p.y - origin.y;
    const double u = c * dx + s * dy, v = -s * dx + c * dy;
    return {ox + u * scale, oy - v * scale};
  }
};

std::string Polyline(const View& v, const std::vector<Point>& pts, const std::string& style) {
  std::string d;
  for (Point p : pts) {
    Point q = v.Map(p);
    absl::StrAppendFormat(&d, "%.1f,%.1f ", q.x, q.y);
  }
  return absl::StrCat("<polyline fill=\"none\" points=\"", d, "\" ", style, "/>\n");
}

}  // namespace

std::string RenderSvg(const SceneFile& scene, const std::string& id, const std::vector<Panel>& panels) {
  const v1::Agent* target = nullptr;
  for (const auto& a : scene.request.agents())
    if (a.id() == id) target = &a;
  if (!target || target->history_size() < 2) return "";
  const auto& h = target->history();
  View base;
  base.origin = {h[h.size() - 1].x(), h[h.size() - 1].y()};
  double hx = h[h.size() - 1].x() - h[h.size() - 2].x(), hy = h[h.size() - 1].y() - h[h.size() - 2].y();
  const double hn = std::hypot(hx, hy);
  if (hn > 1e-6) base.c = hx / hn, base.s = hy / hn;
  // Panel extent: 3 s behind to the farthest sample ahead, +-15 m across.
  double ahead = 60;
  for (const auto& p : panels) {
    if (p.prediction)
      for (const auto& st : p.prediction->steps()) ahead = std::max(ahead, std::hypot(st.mean().x() - base.origin.x, st.mean().y() - base.origin.y) + 15);
  }
  const double behind = 60, half_width = 20;
  const double width = 700, height = width * 2 * half_width / (ahead + behind);
  base.scale = width / (ahead + behind);
  std::string svg = absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" font-family=\"sans-serif\" font-size=\"12\">\n"
      "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n", width, (height + 30) * panels.size() + 30);
  for (size_t k = 0; k < panels.size(); ++k) {
    View v = base;
    v.ox = behind * v.scale;
    v.oy = (height + 30) * k + 20 + height / 2;
    const Panel& panel = panels[k];
    absl::StrAppendFormat(&svg, "<text x=\"6\" y=\"%.0f\">%s</text>\n", (height + 30) * k + 14, panel.title);
    absl::StrAppendFormat(&svg, "<rect x=\"0\" y=\"%.0f\" width=\"%.0f\" height=\"%.0f\" fill=\"#f6f6f6\" stroke=\"#ccc\"/>\n",
                          (height + 30) * k + 20, width, height);
    for (const auto& a : scene.request.agents()) {
      if (a.id() == id) continue;
      std::vector<Point> pts;
      for (const auto& p : a.history()) pts.push_back({p.x(), p.y()});
      svg += Polyline(v, pts, "stroke=\"#888\" stroke-width=\"2\"");
      Point q = v.Map(pts.back());
      absl::StrAppendFormat(&svg, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3\" fill=\"#888\"/>\n", q.x, q.y);
    }
    std::vector<std::vector<Point>> samples = panel.samples;
    if (panel.prediction && samples.empty())
      for (const auto& t : panel.prediction->samples()) {
        samples.emplace_back();
        for (const auto& p : t.points()) samples.back().push_back({p.x(), p.y()});
      }
    for (auto& s : samples) {
      s.insert(s.begin(), base.origin);
      svg += Polyline(v, s, "stroke=\"#f0a030\" stroke-opacity=\"0.5\" stroke-width=\"1\"");
    }
    if (panel.prediction) {
      std::vector<Point> mean = {base.origin};
      for (const auto& st : panel.prediction->steps()) mean.push_back({st.mean().x(), st.mean().y()});
      for (int i = 4; i < panel.prediction->steps_size(); i += 5) {
        const auto& st = panel.prediction->steps(i);
        Point c = v.Map({st.mean().x(), st.mean().y()});
        // The ellipse's angle is in the world frame; the view turns it by -heading, and SVG's y is down.
        const double deg = -(st.ellipse95().angle() - std::atan2(base.s, base.c)) * 180 / M_PI;
        absl::StrAppendFormat(&svg,
                              "<ellipse cx=\"%.1f\" cy=\"%.1f\" rx=\"%.2f\" ry=\"%.2f\" transform=\"rotate(%.1f %.1f %.1f)\" "
                              "fill=\"#d03030\" fill-opacity=\"0.12\" stroke=\"#d03030\" stroke-opacity=\"0.6\"/>\n",
                              c.x, c.y, std::max(0.5, st.ellipse95().semi_major() * v.scale),
                              std::max(0.5, st.ellipse95().semi_minor() * v.scale), deg, c.x, c.y);
      }
      svg += Polyline(v, mean, "stroke=\"#d03030\" stroke-width=\"2.5\"");
    }
    if (auto t = scene.truth.find(id); t != scene.truth.end()) {
      std::vector<Point> truth = {base.origin};
      truth.insert(truth.end(), t->second.begin(), t->second.end());
      svg += Polyline(v, truth, "stroke=\"#20a040\" stroke-width=\"2\" stroke-dasharray=\"6,4\"");
    }
    std::vector<Point> hist;
    for (const auto& p : h) hist.push_back({p.x(), p.y()});
    svg += Polyline(v, hist, "stroke=\"#2050d0\" stroke-width=\"3\"");
  }
  absl::StrAppendFormat(&svg,
                        "<text x=\"6\" y=\"%.0f\" fill=\"#555\">blue: target history, grey: neighbours, orange: samples,</text>\n"
                        "<text x=\"6\" y=\"%.0f\" fill=\"#555\">red: mean and 95%% ellipses at 1-5 s, green dashed: ground truth; "
                        "1 m = %.1f px</text>\n</svg>\n",
                        (height + 30) * panels.size() + 4, (height + 30) * panels.size() + 20, base.scale);
  return svg;
}

}  // namespace equidiff::client
