// The error catalogue (tests/data/bad/EXPECTED): each malformed input gives its exact message and
// exit code 2, and writes no output file.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/test_support.h"

namespace charsim {
namespace {

TEST(Errors, CatalogueGivesExactMessages) {
  std::ifstream in(charsim::testing::SourceDir() + "/tests/data/bad/EXPECTED");
  ASSERT_TRUE(in) << "tests/data/bad/EXPECTED is missing";
  charsim::testing::TempDir dir;
  std::string line;
  int cases = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const size_t bar = line.find(" | ");
    ASSERT_NE(bar, std::string::npos) << line;
    const std::string args = line.substr(0, bar), expected = line.substr(bar + 3);
    const bool writes = args.rfind("track", 0) == 0;
    const std::string outputs = writes ? " -o " + dir.file("o.bvh") + " --report " + dir.file("r.json") : "";
    std::string out;
    const int code = charsim::testing::RunCommand(
        "cd " + charsim::testing::SourceDir() + " && " + charsim::testing::CharsimBinary() + " " + args + outputs, &out);
    EXPECT_EQ(code, 2) << args << "\n" << out;
    EXPECT_EQ(out, "charsim: error: " + expected + "\n") << args;
    EXPECT_FALSE(std::filesystem::exists(dir.file("o.bvh"))) << args;
    EXPECT_FALSE(std::filesystem::exists(dir.file("r.json"))) << args;
    ++cases;
  }
  EXPECT_GE(cases, 20);
}

}  // namespace
}  // namespace charsim
