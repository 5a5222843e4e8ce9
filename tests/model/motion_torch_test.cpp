// The libtorch g (and g⁻¹) agree with the Eigen versions and with HumanML3D's clip; g's gradient
// matches finite differences.
#include "model/motion_torch.hpp"

#include <gtest/gtest.h>

#include "nodes/io/npy.hpp"
#include "nodes/motion/motion.hpp"
#include "util/test_util.hpp"

namespace pr::model {
namespace motion_torch_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using motion::Features;
using motion::Frames;

torch::Tensor to_tensor(const Features& f) {
  auto t = torch::empty({f.rows(), f.cols()}, torch::kFloat64);
  std::memcpy(t.data_ptr<double>(), f.data(), sizeof(double) * f.size());
  return t;
}

torch::Tensor to_tensor(const Frames& fr) {
  auto t = torch::empty({static_cast<int64_t>(fr.size()), 22, 3}, torch::kFloat64);
  auto a = t.accessor<double, 3>();
  for (std::size_t i = 0; i < fr.size(); ++i)
    for (int j = 0; j < 22; ++j)
      for (int k = 0; k < 3; ++k) a[static_cast<int64_t>(i)][j][k] = fr[i][j][k];
  return t;
}

TEST(MotionTorch, GMatchesHumanMl3dAndEigen) {
  if (!test::has_data()) GTEST_SKIP();
  auto vecs = read_npy(test::data_dir() + "/humanml3d/new_joint_vecs/012314.npy");
  Features f(170, 263);
  for (int r = 0; r < 170; ++r)
    for (int d = 0; d < 263; ++d) f(r, d) = vecs.data[r * 263 + d];
  auto g = features_to_joints(to_tensor(f));
  auto ref = to_tensor(test::humanml3d_clip());
  EXPECT_LE((g - ref).abs().max().item<double>(), 1e-5);
  auto eig = to_tensor(motion::features_to_joints(f));
  EXPECT_LE((g - eig).abs().max().item<double>(), 1e-12);
  // float32, as the model uses it.
  auto g32 = features_to_joints(to_tensor(f).to(torch::kFloat32));
  EXPECT_LE((g32.to(torch::kFloat64) - ref).abs().max().item<double>(), 1e-4);
}

TEST(MotionTorch, BatchedEqualsOneByOne) {
  torch::manual_seed(3);
  auto f = torch::randn({4, 2, 30, 263}, torch::kFloat64) * 0.1;
  auto all = features_to_joints(f);
  ASSERT_EQ(all.sizes(), (std::vector<int64_t>{4, 2, 30, 22, 3}));
  for (int b = 0; b < 4; ++b)
    for (int c = 0; c < 2; ++c) EXPECT_LE((all[b][c] - features_to_joints(f[b][c])).abs().max().item<double>(), 1e-12);
}

TEST(MotionTorch, InverseMatchesEigenInverse) {
  if (!test::has_data()) GTEST_SKIP();
  const Frames j = test::humanml3d_clip();
  auto t = to_tensor(j).unsqueeze(0);
  // A second clip in the batch: the same motion turned and moved (features must be equal).
  auto rot = torch::tensor({{std::cos(0.7), 0.0, std::sin(0.7)}, {0.0, 1.0, 0.0}, {-std::sin(0.7), 0.0, std::cos(0.7)}},
                           torch::kFloat64);
  auto moved = torch::matmul(t, rot.t()) + torch::tensor({2.0, 0.4, -1.0}, torch::kFloat64);
  auto both = torch::cat({t, moved}, 0);
  auto f = joints_to_features(both);
  auto eig = to_tensor(motion::joints_to_features(j));
  EXPECT_LE((f[0] - eig).abs().max().item<double>(), 1e-9);
  EXPECT_LE((f[1] - eig).abs().max().item<double>(), 1e-9);
  motion::FeatureOptions fixed;
  fixed.fix_facing_bug = true;
  EXPECT_LE((joints_to_features(both, true)[0] - to_tensor(motion::joints_to_features(j, fixed))).abs().max().item<double>(), 1e-9);
}

TEST(MotionTorch, InverseThroughAFullTurnMatchesEigen) {
  motion::Frames f;
  for (int t = 0; t < 80; ++t) {
    const double a = 2 * M_PI * t / 60.0;
    BodyPose p;
    p[0] = Vec3(0, 0.9, 0);
    for (const auto& chain : motion::kChains)
      for (std::size_t k = 1; k < chain.size(); ++k) p[chain[k]] = p[chain[k - 1]] + motion::kTargetOffsets[chain[k]];
    for (auto& j : p) j = Eigen::AngleAxisd(a, Vec3::UnitY()) * j + Vec3(std::sin(a), 0, std::cos(a));
    f.push_back(p);
  }
  auto t = joints_to_features(to_tensor(f).unsqueeze(0))[0];
  EXPECT_LE((t - to_tensor(motion::joints_to_features(f))).abs().max().item<double>(), 1e-9);
}

TEST(MotionTorch, GradientMatchesFiniteDifferences) {
  torch::manual_seed(7);
  const int N = 6;
  auto x = (torch::randn({N, 263}, torch::kFloat64) * 0.3).requires_grad_(true);
  auto w = torch::randn({N, 22, 3}, torch::kFloat64);
  auto loss = [&](const torch::Tensor& in) { return (features_to_joints(in) * w).sum(); };
  loss(x).backward();
  auto grad = x.grad().clone();
  torch::NoGradGuard ng;
  const double h = 1e-6;
  double worst = 0;
  int checked = 0;
  for (int n = 0; n < N; ++n)
    for (int d = 0; d < 263; ++d) {
      auto xp = x.detach().clone(), xm = x.detach().clone();
      xp[n][d] += h;
      xm[n][d] -= h;
      const double fd = (loss(xp).item<double>() - loss(xm).item<double>()) / (2 * h);
      worst = std::max(worst, std::abs(fd - grad[n][d].item<double>()));
      ++checked;
    }
  EXPECT_LT(worst, 1e-6) << "over " << checked << " coordinates";
  // Only the root (4) and RIC (63) dims reach the joints; the rest have zero gradient.
  EXPECT_EQ(grad.index({torch::indexing::Slice(), torch::indexing::Slice(67, 263)}).abs().max().item<double>(), 0.0);
  EXPECT_GT(grad.index({torch::indexing::Slice(), torch::indexing::Slice(0, 67)}).abs().max().item<double>(), 0.0);
}

TEST(MotionTorch, RejectsWrongShapes) {
  EXPECT_THROW(features_to_joints(torch::zeros({5, 100})), c10::Error);
  EXPECT_THROW(joints_to_features(torch::zeros({1, 1, 22, 3})), c10::Error);
}

}  // namespace motion_torch_test
}  // namespace pr::model
