// The simulator as a camera, on the caller's thread and on its own: same frames, every pair in order when unpaced,
// the joint angles that belong to each pair, end of stream at the scenario's end, and a timeout instead of a hang.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <vector>

#include "drivers/camera/sim_source.hpp"
#include "sim/scenario.hpp"

namespace safetyd::drivers {
namespace {

sim::Simulator make_sim(double duration_s) {
  auto spec = sim::default_scenario();
  spec.duration_s = duration_s;
  spec.rig.intrinsics.width = 160;  // small frames: the test is about hand-over, not rendering
  spec.rig.intrinsics.height = 120;
  spec.rig.intrinsics.fx = spec.rig.intrinsics.fy = 40.0;
  spec.rig.intrinsics.cx = 79.5;
  spec.rig.intrinsics.cy = 59.5;
  auto s = sim::Simulator::create(spec);
  EXPECT_TRUE(s) << (s ? "" : s.error().message);
  return std::move(*s);
}

TEST(ThreadedSimStereoSource, UnpacedHandsOverEveryPairInOrderWithItsJoints) {
  auto sim_a = make_sim(0.4);  // 12 frames at 30 fps
  auto sim_b = make_sim(0.4);
  SimStereoSource direct(sim_a, ReplayTiming{});
  ThreadedSimStereoSource threaded(sim_b, ReplayTiming{}, std::chrono::seconds(30));
  std::array<CameraFrame, 2> a{}, b{};
  int n = 0;
  for (;; ++n) {
    const auto ra = direct.read(a);
    const auto rb = threaded.read(b);
    ASSERT_EQ(static_cast<bool>(ra), static_cast<bool>(rb)) << "frame " << n;
    if (!ra) {
      EXPECT_EQ(ra.error(), CameraErrc::kEndOfStream);
      EXPECT_EQ(rb.error(), CameraErrc::kEndOfStream);
      break;
    }
    for (std::size_t i = 0; i < 2; ++i) {
      EXPECT_EQ(a[i].sequence, b[i].sequence);
      EXPECT_EQ(a[i].timestamp, b[i].timestamp);
      EXPECT_EQ(cv::norm(a[i].image, b[i].image, cv::NORM_INF), 0.0) << "frame " << n << " camera " << i;
    }
    EXPECT_EQ(b[0].sequence, static_cast<std::uint64_t>(n));
    EXPECT_EQ(threaded.last_joints(), direct.last_truth().joint_rad);
  }
  EXPECT_EQ(n, 12);
}

// A scenario "stop" fault: the camera delivers nothing in its window, so no pair is handed over for those frames
// (at 30 fps, [0.09 s, 0.19 s) holds frames 3, 4 and 5), by the source on the caller's thread and on its own. The
// next pair is the first after the window, with its own sequence number and time: the reader sees the gap.
TEST(SimStereoSource, StoppedCameraDeliversNoPairsInItsWindow) {
  for (const auto kind : {sim::CameraFault::kStop, sim::CameraFault::kHang}) {  // a hung one delivers none either
    SCOPED_TRACE(static_cast<int>(kind));
    auto spec = sim::default_scenario();
    spec.duration_s = 0.4;  // 12 frames at 30 fps
    spec.rig.intrinsics.width = 160;
    spec.rig.intrinsics.height = 120;
    spec.rig.intrinsics.fx = spec.rig.intrinsics.fy = 40.0;
    spec.rig.intrinsics.cx = 79.5;
    spec.rig.intrinsics.cy = 59.5;
    spec.camera_faults.push_back(sim::CameraFaultSpec{1, kind, 0.09, 0.19});
    auto sim_a = sim::Simulator::create(spec);
    auto sim_b = sim::Simulator::create(spec);
    ASSERT_TRUE(sim_a && sim_b);
    SimStereoSource direct(*sim_a, ReplayTiming{});
    ThreadedSimStereoSource threaded(*sim_b, ReplayTiming{}, std::chrono::seconds(30));
    std::vector<std::uint64_t> seen;
    std::array<CameraFrame, 2> a{}, b{};
    for (;;) {
      const auto ra = direct.read(a);
      const auto rb = threaded.read(b);
      ASSERT_EQ(static_cast<bool>(ra), static_cast<bool>(rb));
      if (!ra) break;
      EXPECT_EQ(a[0].sequence, a[1].sequence);
      EXPECT_EQ(b[1].sequence, a[1].sequence);
      seen.push_back(a[1].sequence);
    }
    EXPECT_EQ(seen, (std::vector<std::uint64_t>{0, 1, 2, 6, 7, 8, 9, 10, 11}));
    EXPECT_FALSE(direct.hanging());  // over once a pair came after the window
  }
}

TEST(ThreadedSimStereoSource, DestroyedWhileRenderingAhead) {
  auto sim = make_sim(2.0);
  {
    ThreadedSimStereoSource threaded(sim, ReplayTiming{}, std::chrono::seconds(30));
    std::array<CameraFrame, 2> b{};
    ASSERT_TRUE(threaded.read(b));
  }  // the render thread waits for the reader; the destructor must wake it and join
  SUCCEED();
}

}  // namespace
}  // namespace safetyd::drivers
