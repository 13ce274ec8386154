#include "equidiff/calibration.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "equidiff/scene.h"
#include "equidiff/track_heading.h"
#include "nlohmann/json.hpp"

namespace equidiff {

bool Calibration::IsIdentity() const {
  for (size_t k = 0; k < horizons_s.size(); ++k)
    if (along[k] != 1.0 || across[k] != 1.0) return false;
  return true;
}

std::pair<double, double> Calibration::ScalesAt(double t) const {
  const size_t n = horizons_s.size();
  if (n == 0) return {1.0, 1.0};
  if (t <= horizons_s[0]) return {along[0], across[0]};
  if (t >= horizons_s[n - 1]) return {along[n - 1], across[n - 1]};
  size_t k = 1;
  while (horizons_s[k] < t) ++k;
  const double w = (t - horizons_s[k - 1]) / (horizons_s[k] - horizons_s[k - 1]);
  return {along[k - 1] + w * (along[k] - along[k - 1]), across[k - 1] + w * (across[k] - across[k - 1])};
}

Point CalibrationHeading(const std::vector<Point>& h) {
  return TravelHeading(h).value_or(Point{0, 0});  // it never moved: no heading, in any frame
}

absl::StatusOr<Calibration> ParseCalibration(const std::string& text) {
  auto bad = [](const std::string& why) { return absl::InvalidArgumentError(absl::StrCat("calibration: ", why)); };
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return bad("not a JSON object");
  Calibration c;
  for (auto [key, out] : {std::pair{"horizons_s", &c.horizons_s}, {"along", &c.along}, {"across", &c.across}}) {
    auto it = j.find(key);
    if (it == j.end() || !it->is_array()) return bad(absl::StrCat("'", key, "' must be an array of numbers"));
    for (const auto& v : *it) {
      if (!v.is_number()) return bad(absl::StrCat("'", key, "' must be an array of numbers"));
      out->push_back(v.get<double>());
    }
  }
  if (c.along.size() != c.horizons_s.size() || c.across.size() != c.horizons_s.size())
    return bad("'horizons_s', 'along' and 'across' must have the same length");
  for (size_t k = 0; k < c.horizons_s.size(); ++k) {
    if (!std::isfinite(c.horizons_s[k]) || (k > 0 && c.horizons_s[k] <= c.horizons_s[k - 1]))
      return bad("'horizons_s' must be finite and increasing");
    if (!std::isfinite(c.along[k]) || !(c.along[k] > 0) || !std::isfinite(c.across[k]) || !(c.across[k] > 0))
      return bad(absl::StrCat("the scales at ", c.horizons_s[k], " s must be finite and > 0"));
  }
  if (auto it = j.find("note"); it != j.end() && it->is_string()) c.note = it->get<std::string>();
  return c;
}

absl::StatusOr<Calibration> CalibrationFromMetadata(const std::map<std::string, std::string>& metadata) {
  auto it = metadata.find("calibration");
  if (it == metadata.end()) return Calibration{};
  return ParseCalibration(it->second);
}

std::string CalibrationJson(const Calibration& c) {
  nlohmann::json j = {{"horizons_s", c.horizons_s}, {"along", c.along}, {"across", c.across}};
  if (!c.note.empty()) j["note"] = c.note;
  return j.dump();
}

void ApplyCalibration(const Calibration& c, const std::vector<Point>& history, double dt,
                      std::vector<std::vector<Point>>* samples) {
  if (samples->empty() || c.horizons_s.empty()) return;
  const Point u = CalibrationHeading(history), v = {-u.y, u.x};
  // A target that never moved has no heading: its deviations are scaled alike in every direction
  // (by the geometric mean of the two scales), so the answer does not depend on the map's axes.
  const bool still = u.x == 0 && u.y == 0;
  const size_t n = samples->size(), steps = (*samples)[0].size();
  for (size_t t = 0; t < steps; ++t) {
    const auto [a, b] = c.ScalesAt(dt * (t + 1));
    if (a == 1.0 && b == 1.0) continue;
    double mx = 0, my = 0;
    for (const auto& s : *samples) mx += s[t].x, my += s[t].y;
    mx /= n;
    my /= n;
    for (auto& s : *samples) {
      const double dx = s[t].x - mx, dy = s[t].y - my;
      if (still) {
        const double g = std::sqrt(a * b);
        s[t] = {mx + g * dx, my + g * dy};
        continue;
      }
      const double da = a * (dx * u.x + dy * u.y), dc = b * (dx * v.x + dy * v.y);
      s[t] = {mx + da * u.x + dc * v.x, my + da * u.y + dc * v.y};
    }
  }
}

}  // namespace equidiff
