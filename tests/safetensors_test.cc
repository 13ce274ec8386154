// Loader: every way a weights file can be broken gives a clear error naming the tensor or
// byte offset, never a crash (CI also runs this under ASan + UBSan).
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "equidiff/engine.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "support/test_scenes.h"

namespace equidiff {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

class LoaderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    bytes_ = ReadBytes(testing::FixtureDir() + "/parity_weights.safetensors");
    ASSERT_GT(bytes_.size(), 8u);
    uint64_t n;
    std::memcpy(&n, bytes_.data(), 8);
    header_ = json::parse(bytes_.substr(8, n));
    data_ = bytes_.substr(8 + n);
  }
  static std::string Build(const json& header, const std::string& data) {
    std::string text = header.dump();
    uint64_t n = text.size();
    std::string out(8, '\0');
    std::memcpy(out.data(), &n, 8);
    return out + text + data;
  }
  // The full load path (parse, config, bind) on in-memory bytes.
  absl::Status Load(const std::string& bytes) {
    auto file = ParseSafetensors(bytes, "test.safetensors");
    if (!file.ok()) return file.status();
    return Engine::FromFile(std::move(*file)).status();
  }
  std::string bytes_, data_;
  json header_;
};

TEST_F(LoaderTest, ValidFileLoads) { EXPECT_TRUE(Load(bytes_).ok()); }

TEST_F(LoaderTest, MissingFileIsNotFound) {
  auto e = Engine::Load("/nonexistent/weights.safetensors");
  EXPECT_EQ(e.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(e.status().message()), HasSubstr("cannot open"));
}

TEST_F(LoaderTest, FileShorterThanHeaderLength) {
  auto s = Load(bytes_.substr(0, 5));
  EXPECT_THAT(std::string(s.message()), HasSubstr("too short for the 8-byte header length"));
}

TEST_F(LoaderTest, TruncatedDataNamesTheTensor) {
  auto s = Load(bytes_.substr(0, bytes_.size() - 100));
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("run past the end"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("tensor '"));
}

TEST_F(LoaderTest, HeaderLengthPastEnd) {
  std::string b = bytes_;
  uint64_t huge = b.size();  // header would need more bytes than the file has
  std::memcpy(b.data(), &huge, 8);
  EXPECT_THAT(std::string(Load(b).message()), HasSubstr("runs past the end of the file"));
  huge = 1ull << 40;
  std::memcpy(b.data(), &huge, 8);
  EXPECT_THAT(std::string(Load(b).message()), HasSubstr("exceeds the 100 MiB limit"));
}

TEST_F(LoaderTest, BadJson) {
  std::string text = "{\"a\": [1, 2";
  uint64_t n = text.size();
  std::string b(8, '\0');
  std::memcpy(b.data(), &n, 8);
  EXPECT_THAT(std::string(Load(b + text).message()), HasSubstr("not valid JSON"));
  text = "[1, 2]";
  n = text.size();
  std::memcpy(b.data(), &n, 8);
  EXPECT_THAT(std::string(Load(b + text).message()), HasSubstr("not a JSON object"));
}

TEST_F(LoaderTest, MissingTensor) {
  json h = header_;
  h.erase("blocks.1.wz.weight");
  auto s = Load(Build(h, data_));
  EXPECT_THAT(std::string(s.message()), HasSubstr("missing tensor 'blocks.1.wz.weight'"));
}

TEST_F(LoaderTest, ExtraTensor) {
  json h = header_;
  h["decoder.bonus"] = h["encoder.gat_b"];  // same bytes, so the offsets overlap too
  auto s = Load(Build(h, data_));
  EXPECT_THAT(std::string(s.message()), HasSubstr("overlap"));
  // An extra tensor with its own bytes is caught by the binder.
  json h2 = header_;
  uint64_t end = data_.size();
  h2["decoder.bonus"] = {{"dtype", "F32"}, {"shape", {2}}, {"data_offsets", {end, end + 8}}};
  auto s2 = Load(Build(h2, data_ + std::string(8, '\0')));
  EXPECT_THAT(std::string(s2.message()), HasSubstr("unexpected tensor 'decoder.bonus'"));
}

TEST_F(LoaderTest, WrongShape) {
  json h = header_;
  auto& t = h["lift.weight"];
  const int64_t rows = t["shape"][0], cols = t["shape"][1];
  t["shape"] = {cols, rows};  // same byte count, transposed
  auto s = Load(Build(h, data_));
  EXPECT_THAT(std::string(s.message()), HasSubstr("tensor 'lift.weight' has shape"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("expected [32,39]"));
}

TEST_F(LoaderTest, ShapeDisagreesWithByteCount) {
  json h = header_;
  h["out.weight"]["shape"] = {25, 31};
  EXPECT_THAT(std::string(Load(Build(h, data_)).message()), HasSubstr("tensor 'out.weight': shape [25,31] needs"));
}

TEST_F(LoaderTest, WrongDtype) {
  json h = header_;
  h["step_in.bias"]["dtype"] = "F16";
  EXPECT_THAT(std::string(Load(Build(h, data_)).message()), HasSubstr("tensor 'step_in.bias': dtype F16, expected F32"));
}

TEST_F(LoaderTest, OverlappingOffsets) {
  json h = header_;
  // Point one tensor 4 bytes into its neighbour's data.
  auto a = h["fuse_out.bias"]["data_offsets"];
  uint64_t begin = a[0].get<uint64_t>() + 4, end = a[1].get<uint64_t>() + 4;
  h["fuse_out.bias"]["data_offsets"] = {begin, end};
  EXPECT_THAT(std::string(Load(Build(h, data_)).message()), HasSubstr("overlap at data byte offset"));
}

TEST_F(LoaderTest, BadOffsetsAndMetadata) {
  json h = header_;
  h["out.weight"]["data_offsets"] = {-1, 5};
  EXPECT_THAT(std::string(Load(Build(h, data_)).message()), HasSubstr("two non-negative integers"));
  json m = header_;
  m["__metadata__"].erase("config");
  EXPECT_THAT(std::string(Load(Build(m, data_)).message()), HasSubstr("no 'config'"));
  json c = header_;
  auto cfg = json::parse(c["__metadata__"]["config"].get<std::string>());
  cfg["channels"] = 30;  // not divisible by heads
  c["__metadata__"]["config"] = cfg.dump();
  EXPECT_THAT(std::string(Load(Build(c, data_)).message()), HasSubstr("divisible"));
  cfg.erase("channels");
  c["__metadata__"]["config"] = cfg.dump();
  EXPECT_THAT(std::string(Load(Build(c, data_)).message()), HasSubstr("missing key 'channels'"));
}

// The fixture has GAT edge geometry (gat_edges 5). Weights written before the option existed
// have no such key and no encoder.gat_e: they are the paper's GAT and must still load.
TEST_F(LoaderTest, GatEdgeOption) {
  auto with_config = [&](json h, auto&& edit) {
    auto cfg = json::parse(h["__metadata__"]["config"].get<std::string>());
    edit(cfg);
    h["__metadata__"]["config"] = cfg.dump();
    return h;
  };
  json old_style = with_config(header_, [](json& c) { c.erase("gat_edges"); c.erase("gat_heading_eps"); });
  EXPECT_THAT(std::string(Load(Build(old_style, data_)).message()), HasSubstr("unexpected tensor 'encoder.gat_e'"));
  old_style.erase("encoder.gat_e");
  EXPECT_TRUE(Load(Build(old_style, data_)).ok());
  json no_tensor = header_;
  no_tensor.erase("encoder.gat_e");
  EXPECT_THAT(std::string(Load(Build(no_tensor, data_)).message()), HasSubstr("missing tensor 'encoder.gat_e'"));
  json bad = with_config(header_, [](json& c) { c["gat_edges"] = 3; });
  EXPECT_THAT(std::string(Load(Build(bad, data_)).message()), HasSubstr("'gat_edges' must be 0 or 5, got 3"));
  json ctx = with_config(header_, [](json& c) { c["variant"] = "equidiff-ctx"; });
  EXPECT_THAT(std::string(Load(Build(ctx, data_)).message()), HasSubstr("'gat_edges' needs the GAT"));
  json eps = with_config(header_, [](json& c) { c["gat_heading_eps"] = 0.0; });
  EXPECT_THAT(std::string(Load(Build(eps, data_)).message()), HasSubstr("'gat_heading_eps' must be > 0"));
}

// Weights that are NaN or Inf would serve NaN: refused at load, naming the tensor.
TEST_F(LoaderTest, NonFiniteWeightsAreRefusedNamingTheTensor) {
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    std::string d = data_;
    const uint64_t begin = header_.at("step_in.bias").at("data_offsets")[0].get<uint64_t>();
    std::memcpy(d.data() + begin + 4 * 3, &bad, 4);  // step_in.bias[3]
    auto s = Load(Build(header_, d));
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(s.message()), HasSubstr("tensor 'step_in.bias' holds a non-finite value"));
    EXPECT_THAT(std::string(s.message()), HasSubstr("at flat index 3"));
  }
}

// Random bytes changed in the header and the data: every load ends in OK or in an
// INVALID_ARGUMENT that names the file or the weights, never a crash, a hang or another
// code; and the corruption is noticed often enough that the checks are doing something.
TEST_F(LoaderTest, RandomCorruptionGivesANamedErrorOrALoadableFile) {
  std::mt19937 gen(1);
  const size_t header_end = 8 + header_.dump().size();
  int refused = 0;
  for (int i = 0; i < 300; ++i) {
    std::string b = bytes_;
    // Half the runs corrupt the length and header, half anywhere (the data included).
    std::uniform_int_distribution<size_t> pos(0, i % 2 ? b.size() - 1 : std::min(b.size() - 1, header_end));
    for (int j = 0; j < 3; ++j) b[pos(gen)] = static_cast<char>(gen());
    const absl::Status s = Load(b);
    if (s.ok()) continue;
    ++refused;
    const std::string m(s.message());
    EXPECT_TRUE(s.code() == absl::StatusCode::kInvalidArgument || s.code() == absl::StatusCode::kUnimplemented)
        << "run " << i << ": " << s;
    EXPECT_TRUE(m.rfind("test.safetensors: ", 0) == 0 || m.rfind("weights: ", 0) == 0 || m.find("config") != std::string::npos)
        << "run " << i << ": the message names neither the file nor the weights: " << m;
  }
  EXPECT_GT(refused, 100) << "most corruptions of the header must be noticed";
}

}  // namespace
}  // namespace equidiff
