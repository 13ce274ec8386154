// NGSIM reader on the real US-101 subset and on every malformed-input case; the CSV layout.
#include <cstdio>
#include <fstream>
#include <set>

#include "equidiff/data/ngsim_reader.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace equidiff::data {
namespace {

using ::testing::HasSubstr;

const std::string kReal = EQUIDIFF_NGSIM_SUBSET;

std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

const char* kRawRow = "31 63 465 1118846985200 53.509 38.625 0 0 0 0 0 35.69 0.00 5 0 0 60.02 1.68\n";

TEST(NgsimReaderTest, RealSubsetCountsAndUnits) {
  int64_t progress_calls = 0;
  ReaderOptions o;
  o.progress = [&](int64_t, int64_t, int64_t) { ++progress_calls; };
  o.progress_every = 50000;
  auto rows = ReadNgsimFile(kReal, o);
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_EQ(rows->size(), 155604u);  // the subset's row count (docs/data.md)
  std::set<int32_t> vehicles;
  for (const auto& r : *rows) vehicles.insert(r.vehicle);
  EXPECT_EQ(vehicles.size(), 290u);
  EXPECT_EQ(progress_calls, 3);
  // First row: Local_X 53.509 ft, Local_Y 38.625 ft.
  EXPECT_EQ((*rows)[0].vehicle, 31);
  EXPECT_EQ((*rows)[0].frame, 63);
  EXPECT_DOUBLE_EQ((*rows)[0].x, 53.509 * 0.3048);
  EXPECT_DOUBLE_EQ((*rows)[0].y, 38.625 * 0.3048);
  EXPECT_EQ((*rows)[0].lane, 5);
}

TEST(NgsimReaderTest, MalformedRowsNameFileLineAndColumn) {
  struct Case {
    std::string row, want;
  } cases[] = {
      {"31 63 465 1118846985200 53.509 38.625 0 0 0 0 0 35.69 0.00 5 0 0 60.02\n", "expected 18 whitespace-separated columns, found 17"},
      {"31 63 465 1118846985200 abc 38.625 0 0 0 0 0 35.69 0.00 5 0 0 60.02 1.68\n", "column 5: Local_X is not a number: 'abc'"},
      {"31.5 63 465 1118846985200 53.509 38.625 0 0 0 0 0 35.69 0.00 5 0 0 60.02 1.68\n", "column 1: Vehicle_ID is not an integer"},
      {"31 63 465 1118846985200 53.509 nan 0 0 0 0 0 35.69 0.00 5 0 0 60.02 1.68\n", "column 6: Local_Y is not a number"},
      {"31 63 465 1118846985200 53.509 38.625 0 0 0 0 0 35.69 0.00 x 0 0 60.02 1.68\n", "column 14: Lane_ID"},
      {"31 63 465 1118846985200 53.509 38.625 0 0 0 0 0 35.69 0.00 5 0 0 60.02 1.68 7\n", "found 19"},
  };
  for (const auto& c : cases) {
    const std::string path = WriteTemp("bad.txt", std::string(kRawRow) + c.row);
    auto rows = ReadNgsimFile(path);
    ASSERT_FALSE(rows.ok()) << c.row;
    EXPECT_THAT(std::string(rows.status().message()), HasSubstr(path + ":2: "));
    EXPECT_THAT(std::string(rows.status().message()), HasSubstr(c.want));
    // With skip_malformed the bad row is counted and the good one kept.
    ReaderOptions o;
    o.skip_malformed = true;
    auto reader = NgsimReader::Open(path, o);
    NgsimRow row;
    int n = 0;
    while (*reader->Next(&row)) ++n;
    EXPECT_EQ(n, 1);
    EXPECT_EQ(reader->skipped(), 1);
  }
}

TEST(NgsimReaderTest, MissingFileAndEmptyFile) {
  EXPECT_EQ(ReadNgsimFile("/nonexistent/x.txt").status().code(), absl::StatusCode::kNotFound);
  auto rows = ReadNgsimFile(WriteTemp("empty.txt", "\n\n"));
  ASSERT_TRUE(rows.ok());
  EXPECT_TRUE(rows->empty());
}

const char* kCsvHeader =
    "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,v_length,v_Width,"
    "v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,Direction,Movement,Preceding,Following,"
    "Space_Headway,Time_Headway,Location\n";

TEST(NgsimReaderTest, CsvExportLayout) {
  const std::string path = WriteTemp(
      "export.csv", std::string(kCsvHeader) +
                        "515,2330,1123,1118848075000,30.034,188.062,6451203.729,1873252.549,14.5,4.9,2,40.0,0,2,"
                        ",,,,,,0,0,0,0,us-101\n"
                        "2224,6548,1047,1113437521100,41.429,472.901,6042814.264,2133542.012,14.3,6.4,2,29.63,0,3,"
                        ",,,,,,2218,2232,54.1,1.83,i-80\n");
  auto all = ReadNgsimFile(path);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].vehicle, 515);
  EXPECT_EQ((*all)[1].frame, 6548);
  EXPECT_DOUBLE_EQ((*all)[1].y, 472.901 * 0.3048);
  ReaderOptions o;
  o.location = "i-80";
  auto i80 = ReadNgsimFile(path, o);
  ASSERT_EQ(i80->size(), 1u);
  EXPECT_EQ((*i80)[0].vehicle, 2224);
  // A short row names its line.
  auto bad = ReadNgsimFile(WriteTemp("bad.csv", std::string(kCsvHeader) + "515,2330,1123\n"));
  EXPECT_THAT(std::string(bad.status().message()), HasSubstr(":2: column 4: expected 25 comma-separated columns, found 3"));
  // A header without Location is refused.
  std::string header(kCsvHeader);
  header.replace(header.find("Location"), 8, "Place");
  auto nohdr = ReadNgsimFile(WriteTemp("nohdr.csv", header));
  EXPECT_THAT(std::string(nohdr.status().message()), HasSubstr("lacks column 'Location'"));
}

}  // namespace
}  // namespace equidiff::data
