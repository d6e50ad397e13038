// Headless rendering: the image of a known pose, the ghost, PNG round trips, the viewer's errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "model/error.h"
#include "tests/test_support.h"
#include "viewer/image.h"
#include "viewer/render.h"

namespace charsim {
namespace {

using charsim::testing::RunCommand;
using viewer::Image;

// The CLI with LeakSanitizer's exit check off (other ASan checks stay on): `view` and `render`
// pause LSan for Mesa's driver allocations, but under xvfb LSan's own stop-the-world tracer was
// seen to crash (signal 11) at exit in one of two clean-clone runs. Ignored by normal builds.
std::string Cli() { return "env ASAN_OPTIONS=\"${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0\" " + charsim::testing::CharsimBinary(); }

// Pixels of the body's colour (orange: red well above blue) within the central third of the image.
int BodyPixelsNearCentre(const Image& im) {
  int n = 0;
  for (int y = im.height / 3; y < 2 * im.height / 3; ++y) {
    for (int x = im.width / 3; x < 2 * im.width / 3; ++x) {
      const uint8_t* p = im.at(x, y);
      n += p[0] > 90 && p[0] > p[2] + 50 && p[1] > p[2] ? 1 : 0;
    }
  }
  return n;
}

// Pixels of the ghost's colour (blue well above red) anywhere.
int GhostPixels(const Image& im) {
  int n = 0;
  for (int y = 0; y < im.height; ++y) {
    for (int x = 0; x < im.width; ++x) {
      const uint8_t* p = im.at(x, y);
      n += p[2] > 90 && p[2] > p[0] + 40 ? 1 : 0;
    }
  }
  return n;
}

TEST(Render, OneFrameOfAKnownPoseHeadless) {
  charsim::testing::TempDir dir;
  // The tracked wave at 1 s: the right arm raised, the simulated body and the ghost both drawn.
  const std::string base = Cli() + " render configs/motions/wave.yaml --track --frames 30:31 --width 320 --height 240 --no-overlay ";
  std::string out;
  ASSERT_EQ(RunCommand("env -u DISPLAY -u WAYLAND_DISPLAY " + base + "--out " + dir.file("ghost"), &out), 0) << out;
  ASSERT_EQ(RunCommand("env -u DISPLAY -u WAYLAND_DISPLAY " + base + "--no-ghost --out " + dir.file("solid"), &out), 0) << out;
  EXPECT_FALSE(std::filesystem::exists(dir.file("ghost/frame_000029.png")));
  EXPECT_FALSE(std::filesystem::exists(dir.file("ghost/frame_000031.png")));
  const Image ghost = viewer::ReadPng(dir.file("ghost/frame_000030.png"));
  const Image solid = viewer::ReadPng(dir.file("solid/frame_000030.png"));
  for (const Image* im : {&ghost, &solid}) {
    EXPECT_EQ(im->width, 320);
    EXPECT_EQ(im->height, 240);
    std::set<uint32_t> colours;
    for (size_t i = 0; i + 2 < im->rgb.size(); i += 3) colours.insert(im->rgb[i] << 16 | im->rgb[i + 1] << 8 | im->rgb[i + 2]);
    EXPECT_GT(colours.size(), 50u) << "the image is (nearly) uniform";
    EXPECT_GT(BodyPixelsNearCentre(*im), 100) << "no body-coloured pixels near the centre";
  }
  EXPECT_GT(GhostPixels(ghost), 50) << "the ghost is not visible";
  EXPECT_LT(GhostPixels(solid), 5) << "ghost-coloured pixels with --no-ghost";
}

TEST(Render, VideoThroughFfmpegOrAClearError) {
  charsim::testing::TempDir dir;
  std::string out;
  const std::string cmd = Cli() + " render configs/motions/stand.yaml --frames 0:5 --width 160 --height 120 --video " + dir.file("s.mp4");
  if (RunCommand("command -v ffmpeg >/dev/null") != 0) {
    EXPECT_EQ(RunCommand(cmd, &out), 2);
    EXPECT_NE(out.find("--video needs ffmpeg"), std::string::npos) << out;
    EXPECT_FALSE(std::filesystem::exists(dir.file("s.mp4")));
    return;
  }
  ASSERT_EQ(RunCommand(cmd, &out), 0) << out;
  ASSERT_EQ(RunCommand("ffprobe -v error -count_frames -show_entries stream=width,height,nb_read_frames -of csv=p=0 " + dir.file("s.mp4"), &out), 0);
  EXPECT_EQ(out, "160,120,5\n");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), {}), 1) << "a temporary file was left";
}

TEST(Render, TheSkinReplacesTheCapsules) {
  charsim::testing::TempDir dir;
  std::string out;
  const std::string base = Cli() + " render configs/motions/wave.yaml --track --frames 30:31 --width 320 --height 240 --no-overlay --no-ghost ";
  ASSERT_EQ(RunCommand("env -u DISPLAY " + base + "--skin --out " + dir.file("skin"), &out), 0) << out;
  ASSERT_EQ(RunCommand("env -u DISPLAY " + base + "--out " + dir.file("caps"), &out), 0) << out;
  const Image skin = viewer::ReadPng(dir.file("skin/frame_000030.png"));
  const Image caps = viewer::ReadPng(dir.file("caps/frame_000030.png"));
  EXPECT_GT(BodyPixelsNearCentre(skin), 100);
  // The skin is a different picture of the same body: the images differ, but not everywhere.
  int differ = 0;
  for (size_t i = 0; i < skin.rgb.size(); i += 3) differ += skin.rgb[i] != caps.rgb[i] || skin.rgb[i + 2] != caps.rgb[i + 2] ? 1 : 0;
  EXPECT_GT(differ, 200);
  EXPECT_LT(differ, 320 * 240 / 4);
}

TEST(Render, PngRoundTripIsExact) {
  charsim::testing::TempDir dir;
  Image a;
  a.width = 7;
  a.height = 5;
  for (int i = 0; i < 3 * 7 * 5; ++i) a.rgb.push_back(static_cast<uint8_t>(i * 37));
  viewer::WritePng(dir.file("a.png"), a);
  const Image b = viewer::ReadPng(dir.file("a.png"));
  EXPECT_EQ(b.width, 7);
  EXPECT_EQ(b.height, 5);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()), {}), 1) << "a temporary file was left";
}

TEST(Render, FrameRanges) {
  viewer::RenderOptions o;
  viewer::ParseFrameRange("3:10", &o);
  EXPECT_EQ(o.first, 3);
  EXPECT_EQ(o.last, 10);
  viewer::ParseFrameRange("4:", &o);
  EXPECT_EQ(o.last, -1);
  viewer::ParseFrameRange("6", &o);
  EXPECT_EQ(o.first, 6);
  EXPECT_EQ(o.last, 7);
  for (const char* bad : {"", "5:5", "7:3", "a:b", "-1:3", "1:2:3"}) EXPECT_THROW(viewer::ParseFrameRange(bad, &o), InputError) << bad;
}

TEST(Render, BadRequestsAreClearErrors) {
  charsim::testing::TempDir dir;
  std::string out;
  EXPECT_EQ(RunCommand(Cli() + " render configs/motions/stand.yaml", &out), 2);
  EXPECT_NE(out.find("expected --out DIR"), std::string::npos) << out;
  EXPECT_EQ(RunCommand(Cli() + " render configs/motions/stand.yaml --out " + dir.file("o") + " --frames 5000:5001", &out), 2);
  EXPECT_NE(out.find("the range is empty"), std::string::npos) << out;
  EXPECT_EQ(RunCommand(Cli() + " render configs/motions/stand.yaml --out " + dir.file("o") + " --camera sideways", &out), 2);
  EXPECT_NE(out.find("unknown camera 'sideways'"), std::string::npos) << out;
  // A result file whose hierarchy is not the reference's.
  EXPECT_EQ(RunCommand(Cli() + " convert configs/motions/stand.yaml " + dir.file("stand.bvh"), &out), 0) << out;
  charsim::testing::WriteText(dir.file("tiny.bvh"),
                              "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                              " JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                              "  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n"
                              "0 90 0 0 0 0 0 0 0\n0 90 0 0 0 0 10 0 0\n");
  EXPECT_EQ(RunCommand(Cli() + " render " + dir.file("tiny.bvh") + " --sim " + dir.file("stand.bvh") + " --out " + dir.file("o"), &out), 2);
  EXPECT_NE(out.find("hierarchy differs"), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(dir.file("o/frame_000000.png")));
}

TEST(View, NoDisplayGivesAClearErrorPointingToRender) {
  std::string out;
  EXPECT_EQ(RunCommand("env -u DISPLAY -u WAYLAND_DISPLAY " + Cli() + " view configs/motions/stand.yaml", &out), 1);
  EXPECT_NE(out.find("needs a display"), std::string::npos) << out;
  EXPECT_NE(out.find("charsim render"), std::string::npos) << out;
  EXPECT_EQ(RunCommand(Cli() + " view --help", &out), 0);
  EXPECT_NE(out.find("G       ghost"), std::string::npos) << out;
}

TEST(View, OpensAWindowUnderXvfbPlaysLiveTrackingAndCloses) {
  if (RunCommand("command -v xvfb-run >/dev/null") != 0) GTEST_SKIP() << "xvfb-run is absent (Debian package xvfb): skipping the window test";
  charsim::testing::TempDir dir;
  std::string out;
  ASSERT_EQ(RunCommand("xvfb-run -a -s '-screen 0 800x600x24' " + Cli() + " view configs/motions/wave.yaml --track --width 480 --height 360 "
                       "--quit-after 3 --screenshot " + dir.file("shot.png"), &out), 0) << out;
  const Image im = viewer::ReadPng(dir.file("shot.png"));
  EXPECT_EQ(im.width, 480);
  EXPECT_EQ(im.height, 360);
  EXPECT_GT(BodyPixelsNearCentre(im), 100);
  EXPECT_GT(GhostPixels(im), 20);
}

}  // namespace
}  // namespace charsim
