// End-to-end tests of vbif fold-curve: exit codes, one-line errors, the CSV,
// special_points.json and run.json schemas, and the car's fold curves
// (tests/vehicle/fold_curve_test.cc checks the numbers in depth).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;

struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  int Col(const std::string& name) const {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    return -1;
  }
};

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

Table ReadCsv(const std::string& path) {
  Table t;
  std::ifstream in(path);
  std::string line;
  if (!std::getline(in, line)) return t;
  t.header = Split(line);
  while (std::getline(in, line)) t.rows.push_back(Split(line));
  return t;
}

constexpr double kDeg = M_PI / 180.0;

// 3..20 deg: the two folds of the cornering/donut branch cross the whole
// range (no cusp, no BT); the drifting fold, found from the 3 deg study,
// escapes to infinity near 5.27 deg (a SING end).
TEST(FoldCurveCli, WritesCurvesAndSchemas) {
  const std::string dir = testing::TempDir() + "vbif_fold_curve_test";
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("fold-curve --model 5dof --gamma-deg-range 3:20 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("Fold curves: 3"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(dir + "/fold_curve-4.csv"));

  for (int k = 1; k <= 3; ++k) {
    const Table t = ReadCsv(dir + "/fold_curve-" + std::to_string(k) + ".csv");
    const std::vector<std::string> want = {"step", "Md [N m]", "gamma [rad]", "gamma_deg [deg]",
                                           "v [m/s]", "sigma [m/s]", "omega [rad/s]",
                                           "Omega_r [rad/s]", "Omega_f [rad/s]", "n_unstable",
                                           "type", "bt_test", "cusp_test", "fold_a"};
    ASSERT_EQ(t.header, want) << k;
    ASSERT_GE(t.rows.size(), 3u) << k;
    for (const auto& row : t.rows) ASSERT_EQ(row.size(), want.size()) << k;
    const int g = t.Col("gamma [rad]"), gd = t.Col("gamma_deg [deg]"), ty = t.Col("type");
    for (const auto& row : t.rows) {
      EXPECT_NEAR(std::stod(row[gd]), std::stod(row[g]) / kDeg, 1e-12) << k;
      const std::string type = row[ty];
      EXPECT_TRUE(type == "RG" || type == "EP" || type == "SING") << type;
    }
    if (k <= 2) {
      // Ordered along the curve, from 3 to 20 deg (ends on the bounds).
      EXPECT_EQ(t.rows.front()[ty], "EP");
      EXPECT_EQ(t.rows.back()[ty], "EP");
      EXPECT_NEAR(std::stod(t.rows.front()[gd]), 3.0, 1e-12);
      EXPECT_NEAR(std::stod(t.rows.back()[gd]), 20.0, 1e-12);
      for (size_t i = 1; i < t.rows.size(); ++i)
        EXPECT_GT(std::stod(t.rows[i][g]), std::stod(t.rows[i - 1][g]));
    } else {
      EXPECT_EQ(t.rows.back()[ty], "SING");
    }
  }

  std::ifstream sp_file(dir + "/special_points.json");
  const auto sp = nlohmann::json::parse(sp_file);
  ASSERT_TRUE(sp.is_array());
  int sing = 0;
  for (const auto& p : sp) {
    for (const char* key : {"branch", "type", "params", "state", "eigenvalues", "data", "status"})
      ASSERT_TRUE(p.contains(key)) << key << " in " << p.dump();
    const std::string type = p["type"];
    EXPECT_TRUE(type == "EP" || type == "SING") << type;  // no BT, no CP in 3..20 deg
    EXPECT_TRUE(p["params"]["gamma"].is_number());
    EXPECT_TRUE(p["params"]["Md"].is_number());
    EXPECT_EQ(p["state"].size(), 5u);
    ASSERT_EQ(p["eigenvalues"].size(), 5u);
    for (const auto& e : p["eigenvalues"]) {
      ASSERT_EQ(e.size(), 2u);
      EXPECT_TRUE(e[0].is_number() && e[1].is_number());
    }
    if (type == "SING") {
      ++sing;
      EXPECT_EQ(p["branch"], 3);
      const double g = p["data"]["asymptote_gamma"].get<double>() / kDeg;
      EXPECT_GT(g, 5.0);
      EXPECT_LT(g, 5.5);
      // FoldCurve5.DriftingFoldEscapesToInfinityAtItsAsymptote: 519.475 N m.
      EXPECT_NEAR(p["data"]["asymptote_Md"].get<double>(), 519.475, 0.01);
    }
  }
  EXPECT_EQ(sing, 1);
  // Two EP per fold of the donut branch, one EP (at 3 deg) for the drifting fold.
  EXPECT_EQ(sp.size(), 6u);

  std::ifstream run_file(dir + "/run.json");
  const auto run = nlohmann::json::parse(run_file);
  EXPECT_EQ(run["command"], "fold-curve");
  EXPECT_TRUE(run.contains("vbif_version"));
  EXPECT_EQ(run["parameters"]["m_v"].get<double>(), 1200.0);
  EXPECT_GT(run["options"]["ds_max"].get<double>(), 0.0);
  EXPECT_GE(run["timings"]["total_s"].get<double>(), 0.0);
  // 7 LPs over the three studies (2 at 11.5 deg, 3 at 3 deg, 2 at 20 deg), 3 curves.
  ASSERT_EQ(run["curves"].size(), 7u);
  int followed = 0;
  for (const auto& c : run["curves"]) followed += c.contains("curve");
  EXPECT_EQ(followed, 3);
}

// 20..30 deg: the upper fold has a Bogdanov-Takens point near 26.95 deg.
TEST(FoldCurveCli, ReportsBogdanovTakens) {
  const std::string dir = testing::TempDir() + "vbif_fold_curve_bt_test";
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("fold-curve --gamma-deg-range 20:30 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream sp_file(dir + "/special_points.json");
  const auto sp = nlohmann::json::parse(sp_file);
  int bt = 0;
  for (const auto& p : sp) {
    if (p["type"] != "BT") continue;
    ++bt;
    EXPECT_EQ(p["status"], "converged");
    // FoldCurve5.UpperFoldHasBogdanovTakensWhereTheHopfCurveEnds: 26.9511551579 deg,
    // 622.74816107 N m.
    EXPECT_NEAR(p["params"]["gamma"].get<double>() / kDeg, 26.9511551579, 1e-6);
    EXPECT_NEAR(p["params"]["Md"].get<double>(), 622.74816107, 1e-5);
    EXPECT_TRUE(p["data"]["a"].is_number());
    EXPECT_TRUE(p["data"]["b"].is_number());
  }
  EXPECT_EQ(bt, 1);
  EXPECT_NE(r.out.find("BT"), std::string::npos) << r.out;
}

TEST(FoldCurveCli, BadInputGivesOneLineAndExitTwo) {
  const std::string dir = testing::TempDir() + "vbif_fold_curve_bad";
  ExpectBadInput("fold-curve --gamma-deg-range 20:3 --out " + dir, "gamma-deg-range");
  ExpectBadInput("fold-curve --gamma-deg-range 3-20 --out " + dir, "gamma-deg-range");
  ExpectBadInput("fold-curve --gamma-deg-range 3:x --out " + dir, "HI");
  ExpectBadInput("fold-curve --model 2.5dof --gamma-deg-range 3:20 --out " + dir, "2.5dof");
  ExpectBadInput("fold-curve --gamma-deg-range 3:20", "out");
  ExpectBadInput("fold-curve --gamma-deg-range 3:20 --out " + dir + " --param m_v=-1", "m_v");
  const RunResult h = Vbif("fold-curve --help");
  EXPECT_EQ(h.code, 0);
  EXPECT_NE(h.out.find("usage"), std::string::npos);
}

}  // namespace
