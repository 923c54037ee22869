// End-to-end tests of vbif orbits: exit codes, one-line errors, and the
// orbit CSV, special_points.json, profile and run.json schemas on a short
// range past the first period doubling at gamma = 10 deg
// (tests/vehicle/orbits_test.cc checks the numbers in depth).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

TEST(OrbitsCli, BadInputExitsTwoNamingTheFlagBeforeCreatingTheFolder) {
  const std::string base = "orbits --gamma-deg 10 --vary Md --from 480 --to 550 ";
  ExpectBadInput(base + "--out /dev/null/x --model 2.5dof", "--model");
  ExpectBadInput(base + "--out /dev/null/x --vary v", "--vary");
  ExpectBadInput(base + "--out /dev/null/x --ntst 5", "--ntst");
  ExpectBadInput(base + "--out /dev/null/x --ncol 9", "--ncol");
  ExpectBadInput(base + "--out /dev/null/x --continue-to 500", "--continue-to");
  ExpectBadInput(base + "--out /dev/null/x --label 487.7,abc", "--label");
  ExpectBadInput(base + "--out /dev/null/x --threads 0", "--threads");
  ExpectBadInput(base + "--out /dev/null/x --switch-pd --pd-levels 5", "--pd-levels");
  ExpectBadInput(base + "--out /dev/null/x --pd-levels 2", "--pd-levels");
  ExpectBadInput("orbits --gamma-deg 10 --vary Md --from 550 --to 480 --out /dev/null/x", "--from");
  ExpectBadInput("orbits --gamma-deg nan --vary Md --from 480 --to 550 --out /dev/null/x",
                 "--gamma-deg");
  // All inputs valid: only then the impossible folder is an error.
  ExpectBadInput(base + "--out /dev/null/x", "--out");
  const RunResult h = Vbif("orbits --help");
  EXPECT_EQ(h.code, 0);
  EXPECT_NE(h.out.find("--ntst"), std::string::npos);
}

// A branch that ends before the range does (here on --max-steps) says
// where and why, and the run still succeeds with what it computed.
TEST(OrbitsCli, SaysWhereAndWhyABranchStoppedShortOfTheRange) {
  const std::string dir = testing::TempDir() + "vbif_orbits_short_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --model 5dof --gamma-deg 10 --vary Md --from 486 --to 488.3 "
                           "--ntst 50 --seeds 2 --max-steps 5 --no-check --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("max_steps"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("stopped at Md = 487.5"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("short of the range: max_steps reached"), std::string::npos) << r.out;
  std::filesystem::remove_all(dir);
}

// The command over the whole range: the NSM where the front wheel
// first stops (graze_min:Omega_f) is located on the branch's 80 intervals
// at Md = 543.95894 and its orbit re-solved at its period on 1920, where Md
// is 543.95863 (6e-7 relative: the 80-interval discretisation's error); the
// orbit's line gives both, as special_points.json and run.json do.
TEST(OrbitsCli, GivesBothMdWhereTheRefinedOrbitMovesIt) {
  const std::string dir = testing::TempDir() + "vbif_orbits_full_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --model 5dof --gamma-deg 10 --vary Md --from 480 --to 550 "
                           "--ntst 80 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("orbit NSM (branch 1): Md = 543.9586"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(" (on 1920 intervals; the branch located it at Md = 543.9589"),
            std::string::npos)
      << r.out;
  // Only where it moves: the PD at 488.0890 is re-solved to the same digits.
  EXPECT_NE(r.out.find("orbit PD (branch 1): Md = 488.089001  T ="), std::string::npos) << r.out;
  // The files carry the same two values (to 1e-5 N m, the digits above).
  double located = 0.0, refined = 0.0;
  for (const auto& p : nlohmann::json::parse(Slurp(dir + "/special_points.json")))
    if (p["test"] == "graze_min:Omega_f") located = p["params"]["Md"].get<double>();
  const auto run = nlohmann::json::parse(Slurp(dir + "/run.json"));
  for (const auto& lo : run["labelled"])
    if (lo["label"] == "NSM" && lo["Md"].get<double>() > 540.0) refined = lo["Md"].get<double>();
  EXPECT_NEAR(located, 543.95894, 1e-5);
  EXPECT_NEAR(refined, 543.95863, 1e-5);
  std::filesystem::remove_all(dir);
}

// --switch-pd: the period-doubled orbits from the first period doubling
// come back at the second (a bubble), a branch of their own: its summary
// line, its CSV, and in run.json the parent's two period doublings instead
// of a Hopf point (which plot_orbits.py reads from the Hopf branches only).
TEST(OrbitsCli, SwitchPdContinuesThePeriodDoubledOrbitsToWhereTheyRejoin) {
  const std::string dir = testing::TempDir() + "vbif_orbits_pd_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --gamma-deg 10 --vary Md --from 486 --to 489 --seeds 2 "
                           "--max-steps 400 --no-check --switch-pd --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("1 orbit branch(es) from the Hopf points in [486, 489] and 1 period-doubled"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("branch 2: period-doubled orbits from the PD of branch 1 at Md = 488.0890"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("onset stable (supercritical)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("rejoined (back at the PD of branch 1 at Md = 488.5176"), std::string::npos)
      << r.out;
  EXPECT_EQ(r.out.find("short of the range"), std::string::npos) << r.out;
  EXPECT_FALSE(Slurp(dir + "/orbits-2.csv").empty());
  const auto run = nlohmann::json::parse(Slurp(dir + "/run.json"));
  ASSERT_EQ(run["branches"].size(), 2u);
  EXPECT_TRUE(run["branches"][0].contains("hopf"));
  const auto& b = run["branches"][1];
  EXPECT_FALSE(b.contains("hopf"));
  EXPECT_EQ(b["status"], "rejoined");
  EXPECT_EQ(b["level"], 1);
  EXPECT_EQ(b["period_doubling"]["branch"], 1);
  EXPECT_NEAR(b["period_doubling"]["Md"].get<double>(), 488.0890, 1e-4);
  EXPECT_EQ(b["rejoins"]["branch"], 1);
  EXPECT_NEAR(b["rejoins"]["Md"].get<double>(), 488.5177, 1e-4);
  std::filesystem::remove_all(dir);
}

// At 15 deg the doubled orbits come back on the primary's steep segment,
// where no period doubling of the primary is located: the console and
// run.json give the end's Md and half its period (located false), and the
// primary's own detection saw a PD candidate there that it could not
// locate (its unexplained list: T = 34.8621 s against 34.8634, 4e-5
// relative; asserted to 1e-3, well below the 1e-2 of the located match).
TEST(OrbitsCli, SwitchPdSaysWhereTheDoubledOrbitsRejoinWithoutALocatedPeriodDoubling) {
  const std::string dir = testing::TempDir() + "vbif_orbits_pd15_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --gamma-deg 15 --vary Md --from 505 --to 550 --seeds 2 "
                           "--no-check --switch-pd --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("rejoined (back at the orbit of branch 1 at Md = 515.1806"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("where that branch has no located period doubling"), std::string::npos) << r.out;
  const auto run = nlohmann::json::parse(Slurp(dir + "/run.json"));
  ASSERT_EQ(run["branches"].size(), 2u);
  const auto& rj = run["branches"][1]["rejoins"];
  ASSERT_TRUE(rj.is_object()) << rj;
  EXPECT_FALSE(rj["located"].get<bool>());
  EXPECT_NEAR(rj["Md"].get<double>(), 515.1806, 1e-3);
  const double half = rj["period"].get<double>();
  bool seen = false;
  for (const auto& u : run["branches"][0]["unexplained"]) {
    const std::string s = u.get<std::string>();
    const size_t at = s.find("PD candidate at ");
    const size_t per = s.find("(period ");
    if (at != 0 || per == std::string::npos) continue;
    const double t = std::stod(s.substr(per + 8));
    seen = seen || std::abs(t - half) <= 1e-3 * half;
  }
  EXPECT_TRUE(seen) << run["branches"][0]["unexplained"];
  std::filesystem::remove_all(dir);
}

TEST(OrbitsCli, WritesBranchSpecialPointsProfilesAndRunRecord) {
  const std::string dir = testing::TempDir() + "vbif_orbits_cli_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --model 5dof --gamma-deg 10 --vary Md --from 486 --to 488.3 "
                           "--ntst 50 --seeds 2 --label 487.7 --refine 2 --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("supercritical"), std::string::npos) << r.out;
  const std::string csv = Slurp(dir + "/orbits-1.csv");
  EXPECT_EQ(csv.rfind("step,s,gamma [rad],Md [N m],period [s],amplitude,v_min [m/s]", 0), 0u)
      << csv.substr(0, 200);
  EXPECT_NE(csv.find("mu1_re"), std::string::npos);
  EXPECT_NE(csv.find(",n_unstable,stable,type,"), std::string::npos);
  const auto sp = nlohmann::json::parse(Slurp(dir + "/special_points.json"));
  bool pd = false;
  for (const auto& j : sp) {
    EXPECT_EQ(j["branch"], 1);
    EXPECT_TRUE(j.contains("multipliers"));
    EXPECT_TRUE(j["data"].contains("period"));
    EXPECT_TRUE(j.contains("bracket"));
    if (j["type"] == "PD") {
      pd = true;
      EXPECT_NEAR(j["params"]["Md"].get<double>(), 488.089, 2e-3);
      EXPECT_EQ(j["delta_unstable"], 1);
    }
  }
  EXPECT_TRUE(pd);
  const auto run = nlohmann::json::parse(Slurp(dir + "/run.json"));
  EXPECT_EQ(run["command"], "orbits");
  EXPECT_TRUE(run["options"]["quadratic_predictor"].get<bool>());
  EXPECT_TRUE(run["options"]["deflate_trivial"].get<bool>());
  ASSERT_EQ(run["branches"].size(), 1u);
  EXPECT_NEAR(run["branches"][0]["hopf"]["Md"].get<double>(), 487.514, 2e-3);
  EXPECT_TRUE(run["branches"][0]["estimated_stability_changes"].is_array());
  EXPECT_NE(csv.find(",newton_iterations,n_unstable_estimated,mu_estimated_max_abs\n"),
            std::string::npos);
  bool g = false;
  for (const auto& lo : run["labelled"]) {
    if (lo["label"] != "Md=487.7") continue;
    g = true;
    const auto& mc = lo["monodromy_check"];
    EXPECT_TRUE(mc["agree"].get<bool>());
    // Its own multipliers are reliable: no estimate beside them.
    EXPECT_TRUE(lo["multipliers_reliable"].get<bool>());
    EXPECT_FALSE(lo.contains("n_unstable_estimated"));
    // G is mildly unstable at most and smooth along its orbit (both tires
    // inside their ellipses, wheels turning forward): one shooting segment,
    // no switching restart, a well-conditioned eigenproblem, no limitation.
    EXPECT_EQ(mc["segments"].get<int>(), 1);
    EXPECT_EQ(mc["restarts"].get<int>(), 0);
    EXPECT_GE(mc["multiplier_condition"].get<double>(), 1.0);
    EXPECT_LT(mc["multiplier_condition"].get<double>(), 1e3);
    EXPECT_EQ(mc["limitation"].get<std::string>(), "");
    // CVODE's multipliers, and both deflated sets (the trivial one first:
    // q1^T M q1, 1 to the collocation's and CVODE's error on this smooth
    // orbit, measured ~1e-9), agreeing within the check's tolerance.
    EXPECT_EQ(mc["cvode_multipliers"].size(), 5u);
    EXPECT_LT(mc["deflated_difference"].get<double>(), 1e-6);
    for (const char* side : {"collocation", "cvode"}) {
      const auto& mu = mc["deflated_multipliers"][side];
      ASSERT_EQ(mu.size(), 5u) << side;
      EXPECT_NEAR(mu[0][0].get<double>(), 1.0, 1e-6) << side;
      EXPECT_EQ(mu[0][1].get<double>(), 0.0) << side;
    }
    const std::string prof = Slurp(dir + "/" + lo["profile"].get<std::string>());
    EXPECT_EQ(prof.rfind("t [s],tau,v [m/s]", 0), 0u) << prof.substr(0, 200);
    EXPECT_NE(prof.find("Sx_r"), std::string::npos);
  }
  EXPECT_TRUE(g);
  // The summary's count of the labelled orbits against CVODE, from
  // run.json: those that agree, those that report the limit of their
  // neighbours' multipliers (one_sided), the rest.
  int checked = 0, agreed = 0, limits = 0;
  for (const auto& lo : run["labelled"]) {
    ASSERT_TRUE(lo.contains("multipliers_one_sided_limit"));
    if (!lo.contains("monodromy_check")) continue;
    ++checked;
    const bool a = lo["monodromy_check"]["agree"].get<bool>();
    agreed += a;
    limits += !a && lo["multipliers_one_sided_limit"].get<bool>();
  }
  EXPECT_GE(checked, 2);
  std::ostringstream want;
  want << "CVODE monodromy check: " << agreed << " of " << checked << " labelled orbit(s) agree; "
       << limits << " report(s) the limit of the multipliers of neighbours either side that agree; "
       << checked - agreed - limits << " neither";
  EXPECT_NE(r.out.find(want.str()), std::string::npos) << want.str() << "\n" << r.out;
  std::filesystem::remove_all(dir);
}

// Where the stability returns on the steep segment at 15 deg (past the
// rear tire's grazing), the branch's multipliers have lost the trivial one
// and the estimate locates the change: a PD special point with its
// estimated multipliers (one on the circle at -1) beside the plain ones,
// named in the summary and in run.json.
TEST(OrbitsCli, ReportsTheLocatedEstimatedStabilityChange) {
  const std::string dir = testing::TempDir() + "vbif_orbits_est_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  const RunResult r = Vbif("orbits --gamma-deg 15 --vary Md --from 500 --to 520 --seeds 2 "
                           "--no-check --out " + dir);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("(estimated_period_doubling)"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("not located"), std::string::npos) << r.out;
  const auto sp = nlohmann::json::parse(Slurp(dir + "/special_points.json"));
  int found = 0;
  for (const auto& j : sp) {
    if (j["test"] != "estimated_period_doubling") continue;
    ++found;
    EXPECT_EQ(j["type"], "PD");
    EXPECT_EQ(j["status"], "converged");
    EXPECT_FALSE(j["multipliers_reliable"].get<bool>());
    ASSERT_EQ(j["multipliers_estimated"].size(), 5u);
    // The trivial one first (a product of per-interval Rayleigh quotients
    // on the ntst-80 orbit: near 1, measured 1.6e-4 off); the crossing one
    // (the first non-trivial: 1 -> 0 unstable) on the circle at -1 to the
    // location's tolerance (ln|mu| ~1e-12).
    EXPECT_NEAR(j["multipliers_estimated"][0][0].get<double>(), 1.0, 1e-2);
    EXPECT_NEAR(j["multipliers_estimated"][1][0].get<double>(), -1.0, 1e-9);
    EXPECT_EQ(j["multipliers_estimated"][1][1].get<double>(), 0.0);
    EXPECT_EQ(j["delta_unstable"], -1);
  }
  EXPECT_EQ(found, 1);
  // The summary's count of the points whose trivial multiplier is lost,
  // from the CSV: the located PD (on the circle) is not among them.
  {
    std::istringstream csv(Slurp(dir + "/orbits-1.csv"));
    std::string line, cell;
    std::getline(csv, line);
    std::vector<std::string> head;
    for (std::istringstream h(line); std::getline(h, cell, ',');) head.push_back(cell);
    const auto col = [&](const std::string& name) {
      return static_cast<size_t>(std::find(head.begin(), head.end(), name) - head.begin());
    };
    const size_t rel = col("multipliers_reliable"), type = col("type"), est = col("n_unstable_estimated");
    ASSERT_LT(est, head.size());
    int lost = 0, stable = 0, unstable = 0;
    while (std::getline(csv, line)) {
      std::vector<std::string> f;
      for (std::istringstream r(line); std::getline(r, cell, ',');) f.push_back(cell);
      ASSERT_EQ(f.size(), head.size()) << line;
      if (f[rel] != "0" || f[type] == "PD" || f[type] == "LPC" || f[type] == "NS") continue;
      ++lost;
      stable += f[est] == "0";
      unstable += f[est] != "nan" && f[est] != "0";
    }
    ASSERT_GT(lost, 10);
    std::ostringstream want;
    want << lost << " point(s) with the trivial multiplier lost (multipliers_reliable 0); estimated"
         << " on the mesh split 4 times: " << stable << " stable, " << unstable << " unstable, "
         << lost - stable - unstable << " not settled";
    EXPECT_NE(r.out.find(want.str()), std::string::npos) << want.str() << "\n" << r.out;
  }
  const auto run = nlohmann::json::parse(Slurp(dir + "/run.json"));
  ASSERT_EQ(run["branches"].size(), 1u);
  const auto& loc = run["branches"][0]["estimated_change_locations"];
  ASSERT_EQ(loc.size(), 1u);
  EXPECT_NE(loc[0].get<std::string>().find("located as PD"), std::string::npos) << loc[0];
  std::filesystem::remove_all(dir);
}

}  // namespace
