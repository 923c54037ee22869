// End-to-end tests of the vbif program: exit codes, one-line error messages,
// JSON output schemas.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;

TEST(Cli, BadInputGivesOneLineAndExitTwo) {
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --bogus 1", "bogus");
  ExpectBadInput("steady --gamma-deg 5 --Md", "Md");
  ExpectBadInput("steady --gamma-deg nan --Md 200", "gamma-deg");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --param m_v=-1200", "m_v");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --box v=5:5", "v");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --box v=40:1", "v");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --param mass=3", "mass");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --box speed=1:2", "speed");
  ExpectBadInput("steady --model 7dof --gamma-deg 5 --Md 200", "7dof");
  ExpectBadInput("steady --gamma-deg 5", "Md");
  ExpectBadInput("steady --model 2.5dof --gamma-deg 5 --v -3", "v");
  ExpectBadInput("frobnicate", "frobnicate");
  ExpectBadInput("steady --gamma-deg 5 --Md 200 --params /nonexistent/p.toml", "p.toml");
}

// A numerical failure: exit 1 with the message. An initial MDBM grid of 200^4
// nodes exceeds the guard on the grid size (20 million nodes), which the
// search reports as a status before evaluating anything.
TEST(Cli, NumericalFailureGivesExitOne) {
  const RunResult r = Vbif("steady --gamma-deg 5 --Md 200 --grid 200");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("numerical failure"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
}

// vbif continue writes the run folder: one CSV per branch, the special points
// and the run record, with the schema of the README.
TEST(Cli, ContinueWritesBranchesSpecialPointsAndRunRecord) {
  const std::string dir = testing::TempDir() + "vbif_continue_test";
  const RunResult r =
      Vbif("continue --model 5dof --gamma-deg 10 --vary Md --from 1 --to 900 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream csv(dir + "/branch-1.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("step,s,gamma [rad],Md [N m],v [m/s],sigma [m/s],omega [rad/s]", 0), 0u)
      << header;
  EXPECT_NE(header.find(",n_unstable,stable,type,ds,newton_iterations"), std::string::npos);
  std::ifstream sp_file(dir + "/special_points.json");
  const auto sp = nlohmann::json::parse(sp_file);
  int hb = 0, lp = 0, sing = 0;
  for (const auto& p : sp) {
    for (const char* k : {"branch", "type", "params", "state", "eigenvalues", "data", "bracket"})
      EXPECT_TRUE(p.contains(k)) << k;
    hb += p["type"] == "HB";
    lp += p["type"] == "LP";
    sing += p["type"] == "SING";
    if (p["type"] == "HB") {
      EXPECT_TRUE(p["data"].contains("omega"));
      EXPECT_LT(p["data"]["l1"].get<double>(), 0.0);  // supercritical at 10 deg
    }
  }
  EXPECT_EQ(hb, 1);
  EXPECT_EQ(lp, 2);
  EXPECT_EQ(sing, 1);
  std::ifstream run_file(dir + "/run.json");
  const auto run = nlohmann::json::parse(run_file);
  EXPECT_EQ(run["branches"].size(), 2u);
  EXPECT_EQ(run["parameters"]["m_v"].get<double>(), 1200.0);
}

// vbif hopf-curve: the Hopf curve over 3..20 deg with its GH point between
// 10 and 15 deg (Section 4.3: super- at 10 deg, subcritical at 15 deg).
TEST(Cli, HopfCurveWritesCurveWithGeneralizedHopfPoint) {
  const std::string dir = testing::TempDir() + "vbif_hopf_curve_test";
  const RunResult r = Vbif("hopf-curve --model 5dof --gamma-deg-range 3:20 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream sp_file(dir + "/special_points.json");
  const auto sp = nlohmann::json::parse(sp_file);
  int gh = 0;
  for (const auto& p : sp) {
    if (p["type"] != "GH") continue;
    ++gh;
    const double g = p["params"]["gamma"].get<double>() * 180.0 / M_PI;
    EXPECT_GT(g, 10.0);
    EXPECT_LT(g, 15.0);
  }
  EXPECT_EQ(gh, 1);
  std::ifstream csv(dir + "/hopf_curve.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("step,gamma [rad],Md [N m],v [m/s]", 0), 0u) << header;
  ExpectBadInput("hopf-curve --gamma-deg-range 20:3 --out " + dir, "gamma-deg-range");
}

TEST(Cli, ContinueRejectsBadRanges) {
  ExpectBadInput("continue --gamma-deg 10 --vary Md --from 900 --to 1 --out x", "--from");
  ExpectBadInput("continue --gamma-deg 10 --vary v --from 1 --to 900 --out x", "vary");
  ExpectBadInput("continue --gamma-deg 10 --vary Md --from 1 --to 900", "out");
}

TEST(Cli, HelpOnEverySubcommand) {
  for (const char* c : {"tire", "tire-grid", "steady", "continue", "hopf-curve"}) {
    const RunResult r = Vbif(std::string(c) + " --help");
    EXPECT_EQ(r.code, 0) << c;
    EXPECT_NE(r.out.find("usage"), std::string::npos) << c;
  }
  EXPECT_EQ(Vbif("--help").code, 0);
}

TEST(Cli, SteadyJsonSchema5Dof) {
  const RunResult r = Vbif("steady --model 5dof --gamma-deg 10 --Md 696.7 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["model"], "5dof");
  EXPECT_NEAR(j["inputs"]["gamma_rad"].get<double>(), 10.0 * M_PI / 180.0, 1e-15);
  EXPECT_EQ(j["inputs"]["Md_Nm"].get<double>(), 696.7);
  ASSERT_GE(j["states"].size(), 2u);
  bool drifting = false, donut = false;
  for (const auto& s : j["states"]) {
    for (const char* k : {"v", "sigma", "omega", "Omega_r", "Omega_f", "Sx_r", "Sy_r", "Sx_f",
                          "Sy_f", "saturated_rear", "saturated_front", "eigenvalues",
                          "n_unstable", "type"})
      EXPECT_TRUE(s.contains(k)) << k;
    EXPECT_EQ(s["eigenvalues"].size(), 5u);
    EXPECT_GT(s["n_unstable"].get<int>(), 0);
    drifting |= s["type"] == "drifting";
    donut |= s["type"] == "donut";
  }
  EXPECT_TRUE(drifting);
  EXPECT_TRUE(donut);
}

TEST(Cli, SteadyJsonSchema25Dof) {
  const RunResult r = Vbif("steady --model 2.5dof --gamma-deg 10 --v 6.3 --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["model"], "2.5dof");
  ASSERT_EQ(j["states"].size(), 5u);
  for (const auto& s : j["states"]) {
    EXPECT_TRUE(s.contains("sigma"));
    EXPECT_TRUE(s.contains("omega"));
    EXPECT_FALSE(s.contains("v"));
    EXPECT_EQ(s["eigenvalues"].size(), 2u);
  }
}

TEST(Cli, ParameterFileAndOverrideAreApplied) {
  const std::string path = testing::TempDir() + "vbif_params_test.toml";
  {
    std::ofstream f(path);
    f << "# friction as in the mu = mu0 study of Section 4.2\nmu = 0.9  # [-]\n";
  }
  // With mu = mu0 = 0.9 and a smaller torque the same command still succeeds;
  // a key that is not a parameter is rejected naming file, line and key.
  EXPECT_EQ(Vbif("steady --gamma-deg 5 --Md 200 --params " + path + " --json").code, 0);
  {
    std::ofstream f(path);
    f << "mu = 0.9\nmass = 3\n";
  }
  const RunResult r = Vbif("steady --gamma-deg 5 --Md 200 --params " + path);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find(":2:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("mass"), std::string::npos) << r.err;
}

TEST(Cli, LqrJsonSchemaAndErrors) {
  const RunResult r = Vbif("lqr --gamma-deg 10 --Md 696.7 --state drifting --json");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  for (const char* key : {"state", "inputs", "A", "B", "K", "closed_loop_eigenvalues"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_EQ(j["A"].size(), 5u);
  EXPECT_EQ(j["B"].size(), 5u);
  EXPECT_EQ(j["B"][0].size(), 2u);  // columns gamma, Md
  EXPECT_EQ(j["K"].size(), 2u);     // rows gamma, Md
  EXPECT_EQ(j["K"][0].size(), 5u);
  EXPECT_NEAR(j["inputs"]["gamma"].get<double>(), 10.0 * M_PI / 180.0, 1e-15);
  EXPECT_LT(j["state"]["omega"].get<double>(), 0.0);  // drifting: against the steering
  for (const auto& z : j["closed_loop_eigenvalues"]) EXPECT_LT(z[0].get<double>(), 0.0);
  // No cornering state there: a numerical failure with a reason, exit 1.
  const RunResult none = Vbif("lqr --gamma-deg 10 --Md 696.7 --state cornering");
  EXPECT_EQ(none.code, 1);
  EXPECT_NE(none.err.find("no cornering steady state"), std::string::npos) << none.err;
  EXPECT_TRUE(none.out.empty());
  ExpectBadInput("lqr --gamma-deg 10 --Md 696.7 --state spin", "--state");
  ExpectBadInput("lqr --gamma-deg 10 --Md 696.7 --state donut --q 1,1", "--q");
  ExpectBadInput("lqr --gamma-deg 10 --Md 696.7 --state donut --r 1,-1", "--r");
  ExpectBadInput("lqr --gamma-deg 10 --state donut", "Md");
}

}  // namespace
