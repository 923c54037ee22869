// End-to-end tests of vbif maneuver and vbif tune: a bad maneuver file exits 2
// with one line FILE:LINE: key 'KEY': ... and writes nothing; a short good
// maneuver writes the CSV header and the JSON keys.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;
namespace fs = std::filesystem;

std::string TempFolder(const std::string& name) {
  const std::string dir = testing::TempDir() + "vbif_maneuver_cli_" + std::to_string(::getpid()) + "_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string Write(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string path = dir + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// The donut D of gamma = 10 deg, Md = 696.7 N m as the start, to the 6
// digits vbif lqr prints: the scaled error starts at ~1e-5, below the 1e-3
// tolerance, and the LQR loop keeps it there for the 1 s maneuver.
const char* kGood = R"(# a short maneuver near the donut D
t_end = 1.0
dt = 0.25
standstill_eps = 0.0
initial_state = { v = 4.22612, sigma = -1.00354, omega = 1.11933, Omega_r = 21.7048, Omega_f = 13.9401 }

[[phase]]
name = "D"
target = { type = "donut", gamma_deg = 10, Md = 696.7 }
controller = { source = "lqr" }
)";

// A bad file: exit 2, one line naming FILE:LINE and the key, no output folder.
void ExpectBadFile(const std::string& dir, const std::string& text, int line, const std::string& key) {
  const std::string file = Write(dir, "bad.toml", text);
  const std::string out = dir + "/out";
  const RunResult r = Vbif("maneuver " + file + " --out " + out);
  EXPECT_EQ(r.code, 2) << text << "\nstderr: " << r.err;
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  const std::string want = file + ":" + std::to_string(line) + ": key '" + key + "'";
  EXPECT_NE(r.err.find(want), std::string::npos) << "want " << want << "\nstderr: " << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_FALSE(fs::exists(out)) << "left an output folder";
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".out.tmp"), std::string::npos) << "left " << e.path();
}

TEST(ManeuverCli, BadFilesExitTwoWithFileLineKeyAndWriteNothing) {
  const std::string dir = TempFolder("bad");
  const std::string head = "t_end = 1.0\n\n[[phase]]\nname = \"D\"\n";  // [[phase]] at line 3
  const std::string target = "target = { type = \"donut\", gamma_deg = 10, Md = 696.7 }\n";
  const std::string ctl = "controller = { source = \"lqr\" }\n";
  // Unknown key at top level and inside a phase's table.
  ExpectBadFile(dir, "speed = 3\n" + head + target + ctl, 1, "speed");
  ExpectBadFile(dir, head + target + "controller = { source = \"lqr\", Qx = [1, 1, 1, 1, 1] }\n", 6,
                "controller.Qx");
  // Wrong types.
  ExpectBadFile(dir, "t_end = \"long\"\n" + head.substr(12) + target + ctl, 1, "t_end");
  ExpectBadFile(dir, head + "target = { type = \"donut\", gamma_deg = \"ten\", Md = 696.7 }\n" + ctl, 5,
                "target.gamma_deg");
  ExpectBadFile(dir, head + target + "controller = { source = \"explicit\", K = [[1, 2], [3, 4]] }\n", 6,
                "controller.K");
  // Missing fields: the target of a phase (named at its [[phase]] line), t_end.
  ExpectBadFile(dir, head + ctl, 3, "target");
  ExpectBadFile(dir, "dt = 0.1\n\n[[phase]]\nname = \"D\"\n" + target + ctl, 1, "t_end");
  ExpectBadFile(dir, head + "target = { gamma_deg = 10, Md = 696.7 }\n" + ctl, 5, "target.type");
  // Bad values: an unknown steady-state type, a start time out of order.
  ExpectBadFile(dir, head + "target = { type = \"dunut\", gamma_deg = 10, Md = 696.7 }\n" + ctl, 5,
                "target.type");
  ExpectBadFile(dir, head + target + ctl + "\n[[phase]]\nname = \"E\"\nstart = 2.0\n" + target + ctl, 10,
                "start");
  // TOML syntax error on a key's line.
  ExpectBadFile(dir, "t_end = 1.0.0\n" + head.substr(12) + target + ctl, 1, "t_end");
  // A study's dry run: --out under a character device fails at --out.
  const std::string good = Write(dir, "good.toml", kGood);
  const RunResult r = Vbif("maneuver " + good + " --out /dev/null/vbif-run-dry-run");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.err.find("/dev/null/vbif-run-dry-run"), std::string::npos) << r.err;
  fs::remove_all(dir);
}

TEST(ManeuverCli, WritesTrajectorySummaryAndRunRecord) {
  const std::string dir = TempFolder("ok");
  const std::string file = Write(dir, "good.toml", kGood);
  const std::string out = dir + "/run";
  const RunResult r = Vbif("maneuver " + file + " --out " + out);
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find(" yes "), std::string::npos) << r.out;  // the table's converged column
  std::ifstream csv(out + "/trajectory.csv");
  std::string header, line;
  std::getline(csv, header);
  EXPECT_EQ(header, "t,x,y,psi,v,sigma,omega,Omega_r,Omega_f,gamma,Md,phase");
  int rows = 0;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 5);  // t = 0, 0.25, ..., 1
  std::ifstream sj(out + "/summary.json");
  const nlohmann::json s = nlohmann::json::parse(sj);
  for (const char* key : {"maneuver", "phases", "simulation"}) EXPECT_TRUE(s.contains(key)) << key;
  ASSERT_EQ(s["phases"].size(), 1u);
  const nlohmann::json& p = s["phases"][0];
  for (const char* key : {"index", "name", "t_start", "t_end", "target", "controller", "converged",
                          "peak_steering_deg", "final_error", "saturated_fraction"})
    EXPECT_TRUE(p.contains(key)) << key;
  EXPECT_EQ(p["target"]["type"], "donut");
  EXPECT_EQ(p["controller"]["source"], "lqr");
  EXPECT_EQ(p["controller"]["K"].size(), 2u);
  EXPECT_EQ(p["controller"]["K"][0].size(), 5u);
  EXPECT_EQ(p["controller"]["closed_loop_eigenvalues"].size(), 5u);
  EXPECT_TRUE(p["controller"].contains("Q"));
  for (const char* key : {"status", "t_end", "wall_time_s", "real_time_factor", "steps"})
    EXPECT_TRUE(s["simulation"].contains(key)) << key;
  EXPECT_EQ(s["simulation"]["status"], "success");
  EXPECT_EQ(p["converged"], true);
  EXPECT_EQ(p["t_converge"], 0.0);
  EXPECT_TRUE(fs::exists(out + "/run.json"));
  // A second run into the now non-empty folder needs --force.
  const RunResult again = Vbif("maneuver " + file + " --out " + out);
  EXPECT_EQ(again.code, 2);
  EXPECT_NE(again.err.find("--force"), std::string::npos) << again.err;
  EXPECT_EQ(Vbif("maneuver " + file + " --out " + out + " --force").code, 0);
  // --force never replaces a folder that is not a maneuver output.
  fs::create_directories(dir + "/other");
  Write(dir + "/other", "keep.txt", "x");
  const RunResult other = Vbif("maneuver " + file + " --out " + dir + "/other --force");
  EXPECT_EQ(other.code, 2);
  EXPECT_TRUE(fs::exists(dir + "/other/keep.txt"));
  // Tune with a budget of 3 simulations writes its JSON.
  const RunResult t = Vbif("tune " + file + " --phase 0 --max-evals 3 --out " + dir + "/tune.json");
  ASSERT_EQ(t.code, 0) << t.err;
  std::ifstream tj(dir + "/tune.json");
  const nlohmann::json j = nlohmann::json::parse(tj);
  EXPECT_GE(j["evaluations"].get<int>(), 2);
  EXPECT_LE(j["evaluations"].get<int>(), 3);
  EXPECT_LE(j["best"]["cost"].get<double>(), j["initial"]["cost"].get<double>());
  EXPECT_EQ(j["K"].size(), 2u);
  ExpectBadInput("tune " + file + " --phase 3", "--phase");
  fs::remove_all(dir);
}

// A target whose linearisation is not stabilisable (a locked-wheel skid:
// steering cannot act on sliding tires) is a numerical failure: exit 1, the
// file and the phase's line in the message, no output folder.
TEST(ManeuverCli, FailedDesignExitsOneAndWritesNothing) {
  const std::string dir = TempFolder("design");
  const std::string file = Write(dir, "skid.toml",
                                 "t_end = 1.0\n\n[[phase]]\nname = \"skid\"\n"
                                 "target = { gamma_deg = 10, Md = 0, state = { v = 10, sigma = 0, "
                                 "omega = 0, Omega_r = 0, Omega_f = 0 } }\n"
                                 "controller = { source = \"lqr\" }\n");
  const RunResult r = Vbif("maneuver " + file + " --out " + dir + "/out");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_EQ(Lines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find(file + ":3: phase 0 'skid': LQR design failed"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("not_stabilizable"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/out"));
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".out.tmp"), std::string::npos) << "left " << e.path();
  fs::remove_all(dir);
}

// Every example maneuver file parses: the dry run (an --out under a character
// device, as vbif run uses) gets past the file and stops at --out.
TEST(ManeuverCli, ExampleFilesParse) {
  int files = 0;
  for (const auto& e : fs::directory_iterator(std::string(VBIF_SOURCE_DIR) + "/examples/maneuvers")) {
    if (e.path().extension() != ".toml") continue;
    ++files;
    const RunResult r = Vbif("maneuver " + e.path().string() + " --out /dev/null/vbif-run-dry-run");
    EXPECT_EQ(r.code, 2) << e.path();
    EXPECT_NE(r.err.find("--out: cannot create folder '/dev/null/vbif-run-dry-run'"), std::string::npos)
        << e.path() << ": " << r.err;
  }
  EXPECT_GE(files, 9);  // fig14_donut, fig14_drift, fig15, fig16, their _lqr twins, fig16_lqr_tuned
}

// kind = "maneuver" in a study: the file relative to the study file, the
// run folder renamed into OUT/<name>, a bad maneuver file rejected up front.
TEST(ManeuverCli, RunsAsAStudyTask) {
  const std::string dir = TempFolder("study");
  Write(dir, "good.toml", kGood);
  const std::string study = Write(dir, "study.toml", "[[task]]\nname = \"m\"\nkind = \"maneuver\"\nfile = \"good.toml\"\n");
  const RunResult r = Vbif("run " + study + " --out " + dir + "/out");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir + "/out/m/trajectory.csv"));
  EXPECT_TRUE(fs::exists(dir + "/out/m/summary.json"));
  std::ifstream tj(dir + "/out/m/task.json");
  const nlohmann::json task = nlohmann::json::parse(tj);
  EXPECT_EQ(task["spec"]["file_text"], kGood);
  Write(dir, "bad.toml", "t_end = 1.0\n");
  const std::string bad = Write(dir, "bad_study.toml", "[[task]]\nname = \"b\"\nkind = \"maneuver\"\nfile = \"bad.toml\"\n");
  const RunResult rb = Vbif("run " + bad + " --out " + dir + "/out_bad");
  EXPECT_EQ(rb.code, 2) << rb.err;
  EXPECT_NE(rb.err.find("key 'phase'"), std::string::npos) << rb.err;
  EXPECT_FALSE(fs::exists(dir + "/out_bad"));
  fs::remove_all(dir);
}

}  // namespace
