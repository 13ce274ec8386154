#include "scene_json.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "nlohmann/json.hpp"

namespace equidiff::client {
namespace {

using nlohmann::json;

absl::StatusOr<std::vector<Point>> Points(const json& j, const std::string& field) {
  if (!j.is_array()) return absl::InvalidArgumentError(field + " must be an array of [x, y] pairs");
  std::vector<Point> out;
  for (size_t i = 0; i < j.size(); ++i) {
    const json& p = j[i];
    if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number())
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "] must be [x, y] with two numbers"));
    out.push_back({p[0].get<double>(), p[1].get<double>()});
    if (!std::isfinite(out.back().x) || !std::isfinite(out.back().y))
      return absl::InvalidArgumentError(absl::StrCat(field, "[", i, "] is not finite"));
  }
  return out;
}

}  // namespace

absl::StatusOr<SceneFile> ParseSceneJson(const std::string& text) {
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return absl::InvalidArgumentError("scene file is not valid JSON");
  if (!j.is_object()) return absl::InvalidArgumentError("scene file must be a JSON object");
  SceneFile out;
  auto agents = j.find("agents");
  if (agents == j.end() || !agents->is_array() || agents->empty())
    return absl::InvalidArgumentError("scene file needs a non-empty 'agents' array");
  for (size_t i = 0; i < agents->size(); ++i) {
    const json& a = (*agents)[i];
    const std::string f = absl::StrCat("agents[", i, "]");
    if (!a.is_object()) return absl::InvalidArgumentError(f + " must be an object");
    auto id = a.find("id");
    if (id == a.end() || !(id->is_string() || id->is_number_integer()))
      return absl::InvalidArgumentError(f + ".id must be a string or an integer");
    auto hist = a.find("history");
    if (hist == a.end()) return absl::InvalidArgumentError(f + ".history is missing");
    auto pts = Points(*hist, f + ".history");
    if (!pts.ok()) return pts.status();
    auto* agent = out.request.add_agents();
    agent->set_id(id->is_string() ? id->get<std::string>() : std::to_string(id->get<int64_t>()));
    for (Point p : *pts) {
      auto* q = agent->add_history();
      q->set_x(p.x);
      q->set_y(p.y);
    }
  }
  if (auto t = j.find("target_ids"); t != j.end()) {
    if (!t->is_array()) return absl::InvalidArgumentError("target_ids must be an array");
    for (const json& id : *t) {
      if (!id.is_string()) return absl::InvalidArgumentError("target_ids entries must be strings");
      out.request.add_target_ids(id.get<std::string>());
    }
  }
  if (auto t = j.find("truth"); t != j.end()) {
    if (!t->is_object()) return absl::InvalidArgumentError("truth must be an object of id -> points");
    for (auto it = t->begin(); it != t->end(); ++it) {
      auto pts = Points(it.value(), "truth." + it.key());
      if (!pts.ok()) return pts.status();
      out.truth[it.key()] = *pts;
    }
  }
  return out;
}

absl::StatusOr<SceneFile> ReadSceneJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream s;
  s << in.rdbuf();
  auto r = ParseSceneJson(s.str());
  if (!r.ok()) return absl::InvalidArgumentError(absl::StrCat(path, ": ", r.status().message()));
  return r;
}

std::string SceneToJson(const SceneFile& scene) {
  json j;
  for (const auto& a : scene.request.agents()) {
    json pts = json::array();
    for (const auto& p : a.history()) pts.push_back({p.x(), p.y()});
    j["agents"].push_back({{"id", a.id()}, {"history", pts}});
  }
  for (const auto& id : scene.request.target_ids()) j["target_ids"].push_back(id);
  for (const auto& [id, pts] : scene.truth) {
    json arr = json::array();
    for (Point p : pts) arr.push_back({p.x, p.y});
    j["truth"][id] = arr;
  }
  return j.dump(1);
}

SceneFile SceneFromSample(const Scene& scene, const std::vector<Point>& future, const std::string& target_id) {
  SceneFile out;
  auto add = [&](const std::string& id, const std::vector<Point>& pts) {
    auto* a = out.request.add_agents();
    a->set_id(id);
    for (Point p : pts) {
      auto* q = a->add_history();
      q->set_x(p.x);
      q->set_y(p.y);
    }
  };
  add(target_id, scene.target);
  for (size_t j = 0; j < scene.neighbours.size(); ++j) add("n" + std::to_string(j), scene.neighbours[j]);
  out.request.add_target_ids(target_id);
  out.truth[target_id] = future;
  return out;
}

}  // namespace equidiff::client
