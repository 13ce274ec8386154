// A small inline-SVG chart: linear x and y axes with round-number ticks, and bars, lines and
// dots placed in data coordinates. The HTML load report draws its figures with it. Output is
// well-formed XML (every text passed in is escaped), so the page stays parseable.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace equidiff::client {

// &, <, >, " and ' as character references.
std::string XmlEscape(const std::string& text);

class SvgChart {
 public:
  // x from x_min to x_max, y from 0 to y_max (both widened when empty).
  SvgChart(double x_min, double x_max, double y_max, std::string x_label, std::string y_label, int width = 640,
           int height = 240);

  double X(double x) const;  // pixels
  double Y(double y) const;

  // A bar from x0 to x1 and y0 to y1. `attrs`: extra attributes (already escaped), `title`: tooltip.
  void Bar(double x0, double x1, double y0, double y1, const std::string& colour, const std::string& attrs,
           const std::string& title);
  void Line(const std::vector<std::pair<double, double>>& points, const std::string& colour);
  void Dot(double x, double y, const std::string& colour, const std::string& attrs, const std::string& title);
  // A dashed vertical marker at x with a label at its top.
  void Marker(double x, const std::string& label, const std::string& colour);
  // Coloured boxes with labels along the top right.
  void Legend(const std::vector<std::pair<std::string, std::string>>& label_and_colour);

  // The <svg> element: axes, ticks, labels, then everything added.
  std::string Render(const std::string& attrs = "") const;

 private:
  double x_min_, x_max_, y_max_;
  std::string x_label_, y_label_;
  int width_, height_;
  std::string body_;
};

// Tick positions at a round step (1, 2 or 5 times a power of ten) covering [lo, hi].
std::vector<double> NiceTicks(double lo, double hi, int about);

}  // namespace equidiff::client
