// End-to-end tests of vbif simulate and vbif phase-portrait: bad input exits 2
// with one line and no file; a short run writes the CSV and its JSON.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;

std::string TempFolder(const std::string& name) {
  const std::string dir = testing::TempDir() + "vbif_sim_cli_" + std::to_string(::getpid()) + "_" + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

void ExpectBadInput(const std::string& args, const std::string& named, const std::string& dir) {
  const RunResult r = Vbif(args);
  EXPECT_EQ(r.code, 2) << args << "\nstderr: " << r.err;
  EXPECT_EQ(Lines(r.err), 1) << args << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find(named), std::string::npos) << args << "\nstderr: " << r.err;
  EXPECT_TRUE(std::filesystem::is_empty(dir)) << args << ": left a file";
}

TEST(SimulateCli, BadInputExitsTwoWithOneLineAndNoFile) {
  const std::string dir = TempFolder("bad");
  const std::string out = " --out " + dir + "/t.csv";
  const std::string base = "simulate --gamma-deg 10 --Md 100 ";
  ExpectBadInput(base + "--x0 5,0,0,16 --t-end 1" + out, "--x0", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,nan --t-end 1" + out, "--x0", dir);
  ExpectBadInput(base + "--x0-state spinning --t-end 1" + out, "--x0-state", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --x0-state donut --t-end 1" + out, "--x0", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end -1" + out, "--t-end", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --dt 0" + out, "--dt", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --rtol 2" + out, "--rtol", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --perturb 0.1" + out, "--perturb", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --model 2.5dof" + out, "--model", dir);
  ExpectBadInput(base + "--x0 0,0,0,0,0 --t-end 1 --standstill-eps 0" + out, "--x0", dir);
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --param m_v=-1" + out, "m_v", dir);
  // The batch runner's dry run: an --out under a character device.
  ExpectBadInput(base + "--x0 5,0,0,16,16 --t-end 1 --out /dev/null/vbif-run-dry-run",
                 "/dev/null/vbif-run-dry-run", dir);
  const std::string pp = "phase-portrait --gamma-deg 10 --Md 100 --t-end 1 ";
  ExpectBadInput(pp + "--grid 0 --out " + dir + "/pp", "--grid", dir);
  ExpectBadInput(pp + "--beta-range 0.5:0.1 --out " + dir + "/pp", "--beta-range", dir);
  ExpectBadInput(pp + "--speed -3 --out " + dir + "/pp", "--speed", dir);
  ExpectBadInput(pp + "--out /dev/null/vbif-run-dry-run", "/dev/null/vbif-run-dry-run", dir);
  std::filesystem::remove_all(dir);
}

TEST(SimulateCli, WritesTheTrajectoryAndItsJson) {
  const std::string dir = TempFolder("ok");
  // Straight rolling at 10 m/s without torque: the tires carry no force, so
  // the state stays and x = 10 t exactly (to the integration error).
  const RunResult r = Vbif("simulate --gamma-deg 0 --Md 0 --x0 10,0,0,33.333333333333336,33.333333333333336 "
                           "--t-end 2 --dt 0.5 --out " + dir + "/t.csv");
  ASSERT_EQ(r.code, 0) << r.err;
  std::ifstream f(dir + "/t.csv");
  std::string header, line;
  std::getline(f, header);
  EXPECT_EQ(header.rfind("t [s],event,x [m],y [m],psi [rad],v [m/s]", 0), 0u) << header;
  int rows = 0;
  std::string last;
  while (std::getline(f, line)) {
    ++rows;
    last = line;
  }
  EXPECT_EQ(rows, 5);  // t = 0, 0.5, ..., 2 (no events: nothing crosses)
  std::stringstream ls(last);
  std::string t, ev, x;
  std::getline(ls, t, ',');
  std::getline(ls, ev, ',');
  std::getline(ls, x, ',');
  EXPECT_DOUBLE_EQ(std::stod(t), 2.0);
  EXPECT_NEAR(std::stod(x), 20.0, 1e-6);
  const nlohmann::json j = nlohmann::json::parse(std::ifstream(dir + "/t.json"));
  EXPECT_EQ(j["result"]["status"], "success");
  EXPECT_EQ(j["command"], "simulate");
  EXPECT_EQ(j["result"]["event_names"].size(), 4u);  // the model's switching functions
  std::filesystem::remove_all(dir);
}

}  // namespace
