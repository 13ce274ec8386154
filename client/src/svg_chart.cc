#include "svg_chart.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace equidiff::client {
namespace {

constexpr int kLeft = 64, kRight = 16, kTop = 24, kBottom = 44;  // margins, pixels

std::string TickLabel(double v) {
  if (v == 0) return "0";
  const double a = std::fabs(v);
  return a >= 100 ? absl::StrFormat("%.0f", v) : a >= 1 ? absl::StrFormat("%.4g", v) : absl::StrFormat("%.3g", v);
}

}  // namespace

std::string XmlEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

std::vector<double> NiceTicks(double lo, double hi, int about) {
  if (!(hi > lo)) return {lo};
  const double raw = (hi - lo) / std::max(1, about);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double step = (f <= 1 ? 1 : f <= 2 ? 2 : f <= 5 ? 5 : 10) * mag;
  std::vector<double> ticks;
  for (double t = std::ceil(lo / step - 1e-9) * step; t <= hi + step * 1e-9; t += step) ticks.push_back(t);
  return ticks;
}

SvgChart::SvgChart(double x_min, double x_max, double y_max, std::string x_label, std::string y_label, int width,
                   int height)
    : x_min_(x_min), x_max_(x_max > x_min ? x_max : x_min + 1), y_max_(y_max > 0 ? y_max : 1),
      x_label_(std::move(x_label)), y_label_(std::move(y_label)), width_(width), height_(height) {}

double SvgChart::X(double x) const { return kLeft + (x - x_min_) / (x_max_ - x_min_) * (width_ - kLeft - kRight); }
double SvgChart::Y(double y) const { return height_ - kBottom - y / y_max_ * (height_ - kTop - kBottom); }

void SvgChart::Bar(double x0, double x1, double y0, double y1, const std::string& colour, const std::string& attrs,
                   const std::string& title) {
  absl::StrAppendFormat(&body_,
                        "<rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" height=\"%.2f\" fill=\"%s\" stroke=\"white\" "
                        "stroke-width=\"0.5\" %s><title>%s</title></rect>\n",
                        X(x0), Y(y1), std::max(0.0, X(x1) - X(x0)), std::max(0.0, Y(y0) - Y(y1)), colour, attrs,
                        XmlEscape(title));
}

void SvgChart::Line(const std::vector<std::pair<double, double>>& points, const std::string& colour) {
  std::string d;
  for (const auto& [x, y] : points) absl::StrAppendFormat(&d, "%.2f,%.2f ", X(x), Y(y));
  absl::StrAppend(&body_, "<polyline fill=\"none\" stroke=\"", colour, "\" stroke-width=\"2\" points=\"", d, "\"/>\n");
}

void SvgChart::Dot(double x, double y, const std::string& colour, const std::string& attrs, const std::string& title) {
  absl::StrAppendFormat(&body_, "<circle cx=\"%.2f\" cy=\"%.2f\" r=\"4\" fill=\"%s\" %s><title>%s</title></circle>\n", X(x),
                        Y(y), colour, attrs, XmlEscape(title));
}

void SvgChart::Marker(double x, const std::string& label, const std::string& colour) {
  const bool near_right = X(x) > width_ - kRight - 80;  // label on the line's left, inside the figure
  absl::StrAppendFormat(&body_,
                        "<line x1=\"%.2f\" x2=\"%.2f\" y1=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" stroke-dasharray=\"4 3\"/>"
                        "<text x=\"%.2f\" y=\"%.1f\" fill=\"%s\" text-anchor=\"%s\">%s</text>\n",
                        X(x), X(x), Y(0), Y(y_max_), colour, X(x) + (near_right ? -3 : 3), Y(y_max_) + 10, colour,
                        near_right ? "end" : "start", XmlEscape(label));
}

void SvgChart::Legend(const std::vector<std::pair<std::string, std::string>>& label_and_colour) {
  double x = width_ - kRight - 140.0 * label_and_colour.size();
  for (const auto& [label, colour] : label_and_colour) {
    absl::StrAppendFormat(&body_, "<rect x=\"%.0f\" y=\"4\" width=\"12\" height=\"12\" fill=\"%s\"/>", x, colour);
    absl::StrAppendFormat(&body_, "<text x=\"%.0f\" y=\"14\">%s</text>\n", x + 16, XmlEscape(label));
    x += 140;
  }
}

std::string SvgChart::Render(const std::string& attrs) const {
  std::string s = absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" font-family=\"sans-serif\" "
      "font-size=\"11\" %s>\n",
      width_, height_, width_, height_, attrs);
  const double x0 = X(x_min_), x1 = X(x_max_), y0 = Y(0), y1 = Y(y_max_);
  absl::StrAppendFormat(&s, "<path d=\"M%.1f %.1f V%.1f H%.1f\" stroke=\"#444\" fill=\"none\"/>\n", x0, y1, y0, x1);
  if (!y_label_.empty())  // an unlabelled y axis (a single bar) gets no ticks either
    for (double t : NiceTicks(0, y_max_, 4))
    absl::StrAppendFormat(&s,
                          "<line x1=\"%.1f\" x2=\"%.1f\" y1=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>"
                          "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%s</text>\n",
                          x0, x1, Y(t), Y(t), x0 - 4, Y(t) + 4, TickLabel(t));
  for (double t : NiceTicks(x_min_, x_max_, 6))
    absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%s</text>\n", X(t), y0 + 14, TickLabel(t));
  absl::StrAppendFormat(&s, "<text x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">%s</text>\n", (x0 + x1) / 2, height_ - 8,
                        XmlEscape(x_label_));
  absl::StrAppendFormat(&s, "<text transform=\"translate(14 %.1f) rotate(-90)\" text-anchor=\"middle\">%s</text>\n",
                        (y0 + y1) / 2, XmlEscape(y_label_));
  return s + body_ + "</svg>\n";
}

}  // namespace equidiff::client
