// Branch export: CSV table and special-points JSON.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vbif/continuation/export.h"
#include "vbif/continuation/periodic_export.h"

namespace vbif {
namespace {

Branch TwoPointBranch() {
  Branch b;
  b.param_index = 1;
  b.state_names = {{"x", "m", ""}, {"y", "-", ""}};
  b.param_names = {{"gamma", "rad", ""}, {"Md", "N m", ""}};
  for (int i = 0; i < 2; ++i) {
    BranchPoint p;
    p.step = i;
    p.s = 0.1 * i;
    p.params = Eigen::Vector2d(0.5, 1.0 / 3.0 + i);
    p.param = p.params[1];
    p.x = Eigen::Vector2d(1.0 + i, -2.0);
    p.n_unstable = i;
    p.stable = i == 0;
    p.type = i == 0 ? PointType::kEndPoint : PointType::kFold;
    p.ds = 0.01;
    p.newton_iterations = 3;
    p.eigenvalues = Eigen::Vector2cd(std::complex<double>(0.0, 0.0), std::complex<double>(-1.0, 2.0));
    b.points.push_back(p);
  }
  SpecialPoint sp;
  sp.type = PointType::kFold;
  sp.test_name = "fold";
  sp.point = b.points[1];
  sp.index = 1;
  sp.param_lo = 1.2;
  sp.param_hi = 1.4;
  sp.delta_unstable = 1;
  sp.values["omega"] = 2.0;
  sp.values["bad"] = std::nan("");
  b.special_points.push_back(sp);
  return b;
}

TEST(BranchCsv, HeaderWithUnitsAndRoundTripNumbers) {
  const Branch b = TwoPointBranch();
  DerivedColumns d;
  d.names = {{"r", "m", ""}};
  d.compute = [](const BranchPoint& p) { return std::vector<double>{std::hypot(p.x[0], p.x[1])}; };
  const std::string csv = BranchCsv(b, d);
  std::istringstream is(csv);
  std::string header, row0, row1;
  std::getline(is, header);
  std::getline(is, row0);
  std::getline(is, row1);
  EXPECT_EQ(header,
            "step,s,gamma [rad],Md [N m],x [m],y,r [m],n_unstable,stable,type,ds,newton_iterations");
  // 17 significant digits: 1/3 survives the round trip exactly.
  EXPECT_NE(row0.find("0.33333333333333331"), std::string::npos) << row0;
  EXPECT_EQ(std::stod(row0.substr(row0.find(",0.333") + 1)), 1.0 / 3.0);
  EXPECT_NE(row1.find(",1,0,LP,0.01,3"), std::string::npos) << row1;
  EXPECT_NE(row0.find(",0,1,EP,"), std::string::npos) << row0;
}

TEST(BranchCsv, MismatchedSizesThrow) {
  Branch b = TwoPointBranch();
  b.points[1].x = Eigen::Vector3d(1, 2, 3);
  EXPECT_THROW(BranchCsv(b), std::invalid_argument);
}

TEST(SpecialPointsJson, SchemaOfTheDesign) {
  const Branch b = TwoPointBranch();
  const auto j = nlohmann::json::parse(SpecialPointsJson({&b, &b}, 3));
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[0]["branch"], 3);
  EXPECT_EQ(j[1]["branch"], 4);
  EXPECT_EQ(j[0]["type"], "LP");
  EXPECT_EQ(j[0]["params"]["Md"].get<double>(), 1.0 / 3.0 + 1.0);
  EXPECT_EQ(j[0]["state"]["x"].get<double>(), 2.0);
  EXPECT_EQ(j[0]["eigenvalues"][1][1].get<double>(), 2.0);
  EXPECT_EQ(j[0]["data"]["omega"].get<double>(), 2.0);
  EXPECT_TRUE(j[0]["data"]["bad"].is_null());  // NaN never reaches the file
  EXPECT_EQ(j[0]["bracket"][0].get<double>(), 1.2);
  EXPECT_EQ(j[0]["status"], "converged");
  EXPECT_EQ(j[0]["delta_unstable"], 1);
}

// An orbit branch of two points, the second with its trivial multiplier
// lost and the estimate of EstimateUnreliableStability
// (OrbitPoint::multipliers_estimated): its columns and special-point data
// carry the estimate, the first's "nan".
TEST(PeriodicBranchCsv, EstimateColumnsOnlyWhereTheMultipliersAreNotReliable) {
  PeriodicBranch b;
  b.param_index = 0;
  b.state_names = {{"x", "m", ""}, {"y", "-", ""}};
  b.param_names = {{"Md", "N m", ""}};
  for (int i = 0; i < 2; ++i) {
    OrbitPoint p;
    p.step = i;
    p.params = Eigen::VectorXd::Constant(1, 1.0 + i);
    p.param = p.params[0];
    p.period = 2.0;
    p.x_min = Eigen::Vector2d(-1.0, -1.0);
    p.x_max = Eigen::Vector2d(1.0, 1.0);
    p.multipliers = Eigen::Vector2cd(1.0, 0.25);
    p.switching_min.resize(0);
    p.switching_max.resize(0);
    if (i == 1) {
      p.multipliers = Eigen::Vector2cd(-3.0e7, 2.0e-6);
      p.trivial_distance = 1.0;
      p.multipliers_reliable = false;
      p.n_unstable = 1;
      p.stable = false;
      p.multipliers_estimated = Eigen::Vector2cd(1.0001, -0.75);
      p.n_unstable_estimated = 0;
    }
    b.points.push_back(p);
  }
  std::istringstream is(PeriodicBranchCsv(b));
  std::string header, row0, row1;
  std::getline(is, header);
  std::getline(is, row0);
  std::getline(is, row1);
  const std::string tail = ",ds,newton_iterations,n_unstable_estimated,mu_estimated_max_abs";
  ASSERT_GE(header.size(), tail.size());
  EXPECT_EQ(header.substr(header.size() - tail.size()), tail) << header;
  EXPECT_EQ(row0.substr(row0.size() - 8), ",nan,nan") << row0;
  EXPECT_EQ(row1.substr(row1.size() - 7), ",0,0.75") << row1;
  OrbitSpecialPoint sp;
  sp.type = PointType::kNonsmooth;
  sp.point = b.points[1];
  b.special_points.push_back(sp);
  sp.point = b.points[0];
  b.special_points.push_back(sp);
  const auto j = nlohmann::json::parse(OrbitSpecialPointsJson({&b}));
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[0]["data"]["n_unstable_estimated"], 0);
  EXPECT_EQ(j[0]["data"]["mu_estimated_max_abs"].get<double>(), 0.75);
  EXPECT_FALSE(j[1]["data"].contains("n_unstable_estimated"));
  // The estimate's multipliers beside the plain ones, where there is one.
  EXPECT_FALSE(j[0]["multipliers_reliable"].get<bool>());
  ASSERT_EQ(j[0]["multipliers_estimated"].size(), 2u);
  EXPECT_EQ(j[0]["multipliers_estimated"][1][0].get<double>(), -0.75);
  EXPECT_TRUE(j[1]["multipliers_reliable"].get<bool>());
  EXPECT_FALSE(j[1].contains("multipliers_estimated"));
}

// The stability sequence by the estimate: changes where one side is an
// estimate; points without a settled one are skipped (the change is
// bracketed across them); a change between two reliable points is the
// detection's if they are adjacent, listed if unknown points lie between.
TEST(EstimatedStabilityChanges, ListsChangesWithAnEstimateOnOneSide) {
  PeriodicBranch b;
  // (reliable, n_unstable, n_unstable_estimated)
  const int seq[][3] = {{1, 1, -1}, {0, 1, 1}, {0, 1, 0}, {0, 1, -1}, {0, 0, 1},
                        {1, 1, -1}, {1, 0, -1}, {0, 0, -1}, {1, 1, -1}, {0, 1, 1}};
  for (const auto& q : seq) {
    OrbitPoint p;
    p.multipliers_reliable = q[0] == 1;
    p.n_unstable = q[1];
    p.n_unstable_estimated = q[2];
    // The estimate's multipliers: the trivial one, then one nearest the
    // circle (complex at point 4, negative at 2, positive elsewhere).
    const size_t i = b.points.size();
    const std::complex<double> near = i == 4 ? std::complex<double>(0.5, 0.9)
                                      : i == 2 ? std::complex<double>(-0.9, 0.0)
                                               : std::complex<double>(1.1, 0.0);
    if (!p.multipliers_reliable) p.multipliers_estimated = Eigen::Vector3cd(1.0, near, 1e-9);
    b.points.push_back(p);
  }
  // (before, at, n_unstable before, after): 1 -> 0 by the estimate; 0 -> 1
  // across the unsettled point 3; 5 -> 6 (reliable, adjacent) is the
  // detection's, 6 -> 8 across the unknown point 7 is listed.
  // `through` from the estimated side ("" with none).
  std::vector<std::array<int, 4>> got;
  std::vector<std::string> through;
  for (const EstimatedStabilityChange& c : EstimatedStabilityChanges(b)) {
    got.push_back({c.before, c.at, c.n_unstable_before, c.n_unstable_after});
    through.push_back(c.through);
  }
  const std::vector<std::array<int, 4>> expected = {{1, 2, 1, 0}, {2, 4, 0, 1}, {6, 8, 0, 1}};
  EXPECT_EQ(got, expected);
  EXPECT_EQ(through, (std::vector<std::string>{"-1", "complex", ""}));
  EXPECT_TRUE(EstimatedStabilityChanges(PeriodicBranch()).empty());
}

}  // namespace
}  // namespace vbif
