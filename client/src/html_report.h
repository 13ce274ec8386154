// The load test as one self-contained HTML page (inline SVG and CSS, nothing fetched): the
// run's settings, counts and throughput, latency percentiles and histogram, completions per
// status code over time, and the server-side queue / context / diffusion split; with a sweep,
// a table and charts across its levels first.
//
// Every number on the page is read from the JSON report (LoadReport::ToJson(), the same array
// --json_out writes) and carries where it came from: data-run="i" (the run) and
// data-json="/json/pointer" (RFC 6901, into that run's object), so a reader or a test can
// check the page against the JSON. The page is well-formed XML as well as HTML.
#pragma once

#include <string>

#include "nlohmann/json.hpp"

namespace equidiff::client {

// runs: an array of LoadReport::ToJson() objects, one per run (one, or one per sweep level).
std::string RenderLoadHtml(const nlohmann::json& runs);

}  // namespace equidiff::client
