// End-to-end tests of `vbif run` (batch studies): validation of the study file
// before anything runs, failing tasks, skip / --force / changed spec, and
// identical outputs with 1 or 2 threads and with 2 MPI ranks.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>

#include "vbif_process.h"

namespace {

using namespace vbif::testing_cli;

namespace fs = std::filesystem;

const std::string kVbif = std::string(VBIF_BIN_DIR) + "/vbif";

// A fresh folder for one test (ctest runs tests in parallel processes).
std::string Fresh(const std::string& name) {
  const std::string dir =
      testing::TempDir() + "vbif_run_" + std::to_string(::getpid()) + "_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

std::string ReadText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

nlohmann::json ReadJson(const fs::path& path) { return nlohmann::json::parse(ReadText(path)); }

// Quick tasks (each well under a second): the 2.5-DoF steady states at one
// speed (MDBM in 2-D), and short 2.5-DoF branches in v.
const char* kSteady = R"(
[[task]]
name = "steady_a"
kind = "steady"
model = "2.5dof"
gamma_deg = 10
v = 6.3
json = true
)";

std::string ContinueTask(const std::string& name, double gamma, double from, double to) {
  std::ostringstream os;
  os << "\n[[task]]\nname = \"" << name << "\"\nkind = \"continue\"\nmodel = \"2.5dof\"\n"
     << "gamma_deg = " << gamma << "\nvary = \"v\"\nfrom = " << from << "\nto = " << to << "\n";
  return os.str();
}

// --- validation ------------------------------------------------------------------

// Bad input: exit 2, exactly one line on stderr naming FILE:LINE and the key,
// and no output folder.
void ExpectBadStudy(const std::string& name, const std::string& text, int line,
                    const std::string& key) {
  const std::string dir = Fresh("bad_" + name);
  const std::string study = dir + "/study.toml";
  WriteText(study, text);
  const std::string out = dir + "/out";
  const RunResult r = Vbif("run " + study + " --out " + out);
  const std::string where = "study.toml:" + std::to_string(line) + ": key '" + key + "'";
  EXPECT_EQ(r.code, 2) << name << "\nstderr: " << r.err;
  EXPECT_EQ(Lines(r.err), 1) << name << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find(where), std::string::npos) << name << ": expected " << where << "\nstderr: " << r.err;
  EXPECT_TRUE(r.out.empty()) << name << "\nstdout: " << r.out;
  EXPECT_FALSE(fs::exists(out)) << name << ": the output folder was created";
  fs::remove_all(dir);
}

TEST(Run, BadStudyFilesGiveOneLineWithFileLineKey) {
  // Lines: 1 blank, 2 [[task]], 3 name, 4 kind, 5 model, 6 gamma_deg, 7 v, 8 json.
  const std::string steady = kSteady;
  ExpectBadStudy("unknown_key", steady + "bogus = 1\n", 9, "bogus");
  ExpectBadStudy("not_a_flag_of_kind", steady + "seeds = 3\n", 9, "seeds");
  ExpectBadStudy("table_for_scalar", std::regex_replace(steady, std::regex("v = 6.3"), "v = { a = 1 }"),
                 7, "v");
  ExpectBadStudy("bool_for_value", std::regex_replace(steady, std::regex("v = 6.3"), "v = true"), 7, "v");
  ExpectBadStudy("missing_kind", std::regex_replace(steady, std::regex("kind = \"steady\"\n"), ""), 2,
                 "kind");
  ExpectBadStudy("unknown_kind", std::regex_replace(steady, std::regex("\"steady\""), "\"orbit\""), 4,
                 "kind");
  ExpectBadStudy("missing_name", std::regex_replace(steady, std::regex("name = \"steady_a\"\n"), ""), 2,
                 "name");
  ExpectBadStudy("bad_name", std::regex_replace(steady, std::regex("steady_a"), "a/b"), 3, "name");
  ExpectBadStudy("missing_model", std::regex_replace(steady, std::regex("model = \"2.5dof\"\n"), ""), 2,
                 "model");
  ExpectBadStudy("syntax_error", std::regex_replace(steady, std::regex("v = 6.3"), "v = 6.3.1"), 7, "v");
  ExpectBadStudy("out_is_set_by_run", steady + "out = \"x\"\n", 9, "out");
  // Lines 2-8: the first task; 9 blank, 10 [[task]], 11 its name.
  ExpectBadStudy("duplicate_name", steady + steady, 11, "name");
  // The subcommand's own checks, in a dry run (lines of ContinueTask: 2
  // [[task]], 3 name, 4 kind, 5 model, 6 gamma_deg, 7 vary, 8 from, 9 to).
  const std::string cont = ContinueTask("c", 10, 5, 8);
  ExpectBadStudy("string_for_number",
                 std::regex_replace(cont, std::regex("gamma_deg = 10"), "gamma_deg = \"abc\""), 6,
                 "gamma_deg");
  ExpectBadStudy("unknown_model", std::regex_replace(cont, std::regex("2.5dof"), "7dof"), 5, "model");
  ExpectBadStudy("from_above_to", ContinueTask("c", 10, 9, 8), 8, "from");
  ExpectBadStudy("integer_flag", cont + "seeds = 2.5\n", 10, "seeds");
  ExpectBadStudy("missing_required_flag", std::regex_replace(cont, std::regex("vary = \"v\"\n"), ""), 2,
                 "vary");
  ExpectBadStudy("unknown_vehicle_parameter", cont + "param = { mass = 3 }\n", 10, "param.mass");
  // [defaults] keys must be flags of some task's kind.
  ExpectBadStudy("unused_default", "[defaults]\nseeds = 3\n" + steady, 2, "seeds");
}

// --- running ---------------------------------------------------------------------

// A study with a failing task (the 5-DoF MDBM grid of 200^4 nodes exceeds the
// search's guard, a numerical failure before any evaluation; cli_test.cc):
// the others finish, the exit status is 1, study.json says why.
TEST(Run, FailingTaskDoesNotStopTheOthers) {
  const std::string dir = Fresh("failing");
  WriteText(dir + "/study.toml",
            std::string(kSteady) +
                "\n[[task]]\nname = \"bad\"\nkind = \"steady\"\nmodel = \"5dof\"\ngamma_deg = 5\n"
                "Md = 200\ngrid = 200\n" +
                ContinueTask("branch", 10, 5, 8));
  const RunResult r = Vbif("run " + dir + "/study.toml --out " + dir + "/out --jobs 2");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("task bad failed: numerical failure"), std::string::npos) << r.err;
  const nlohmann::json s = ReadJson(dir + "/out/study.json");
  ASSERT_EQ(s["tasks"].size(), 3u);
  EXPECT_EQ(s["tasks"][0]["status"], "ok");
  EXPECT_EQ(s["tasks"][1]["name"], "bad");
  EXPECT_EQ(s["tasks"][1]["status"], "failed");
  EXPECT_NE(s["tasks"][1]["reason"].get<std::string>().find("numerical failure"), std::string::npos);
  EXPECT_EQ(s["tasks"][2]["status"], "ok");
  EXPECT_EQ(s["failed"], 1);
  EXPECT_EQ(s["ok"], 2);
  // No folder for the failed task, no temporary folders left.
  EXPECT_FALSE(fs::exists(dir + "/out/bad"));
  for (const auto& e : fs::directory_iterator(dir + "/out"))
    EXPECT_NE(e.path().filename().string()[0], '.') << e.path();
  // The finished tasks have their run folders, logs and specs.
  EXPECT_TRUE(fs::exists(dir + "/out/branch/run.json"));
  EXPECT_TRUE(fs::exists(dir + "/out/branch/branch-1.csv"));
  EXPECT_EQ(ReadJson(dir + "/out/branch/task.json")["spec"]["flags"]["from"], 5);
  // The steady task's report (--json) is its log.
  EXPECT_EQ(ReadJson(dir + "/out/steady_a/log.txt")["model"], "2.5dof");
  fs::remove_all(dir);
}

std::vector<std::string> Statuses(const std::string& out) {
  std::vector<std::string> s;
  const nlohmann::json study = ReadJson(out + "/study.json");
  for (const auto& t : study["tasks"]) s.push_back(t["status"]);
  return s;
}

TEST(Run, RerunSkipsFinishedTasksForceAndChangedSpecRerun) {
  const std::string dir = Fresh("rerun");
  const std::string study = dir + "/study.toml", out = dir + "/out";
  WriteText(study, std::string(kSteady) + ContinueTask("branch", 10, 5, 8));
  const std::string run = "run " + study + " --out " + out;
  ASSERT_EQ(Vbif(run).code, 0);
  EXPECT_EQ(Statuses(out), (std::vector<std::string>{"ok", "ok"}));
  const std::string csv = ReadText(out + "/branch/branch-1.csv");

  const RunResult again = Vbif(run);
  EXPECT_EQ(again.code, 0);
  EXPECT_EQ(Statuses(out), (std::vector<std::string>{"skipped", "skipped"}));
  EXPECT_NE(again.err.find("task branch: skipped"), std::string::npos) << again.err;
  EXPECT_EQ(ReadText(out + "/branch/branch-1.csv"), csv);

  EXPECT_EQ(Vbif(run + " --force").code, 0);
  EXPECT_EQ(Statuses(out), (std::vector<std::string>{"ok", "ok"}));

  // A changed range re-runs that task only, and its folder is the new run.
  WriteText(study, std::string(kSteady) + ContinueTask("branch", 10, 5, 9));
  EXPECT_EQ(Vbif(run).code, 0);
  EXPECT_EQ(Statuses(out), (std::vector<std::string>{"skipped", "ok"}));
  EXPECT_EQ(ReadJson(out + "/branch/run.json")["inputs"]["to"], 9.0);
  EXPECT_EQ(ReadJson(out + "/branch/task.json")["spec"]["flags"]["to"], 9);
  fs::remove_all(dir);
}

// Every file under `dir` (relative path -> content), with the timing fields
// masked: they are wall-clock measurements, which differ from run to run
// whatever the scheduling. Excluded: the JSON keys "wall_time_s" and
// "timings_s" (or any key starting with "timings") at any depth (run.json:
// the run and each branch; study.json: each task and the study), and in
// log.txt the "<number> ms" of the reports. The output folder's own path,
// printed in log.txt ("-> DIR/task/"), is replaced by "DIR". Everything else,
// every CSV number included, must match byte for byte.
std::map<std::string, std::string> Tree(const std::string& dir) {
  std::map<std::string, std::string> files;
  std::function<void(nlohmann::json&)> strip = [&](nlohmann::json& j) {
    if (j.is_object()) {
      j.erase("wall_time_s");
      for (auto it = j.begin(); it != j.end();)
        it = it.key().rfind("timings", 0) == 0 ? j.erase(it) : std::next(it);
      for (auto& [k, v] : j.items()) strip(v);
    } else if (j.is_array()) {
      for (auto& v : j) strip(v);
    }
  };
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    const std::string rel = fs::relative(e.path(), dir).string();
    std::string text = ReadText(e.path());
    if (e.path().filename() == "log.txt") {
      text = std::regex_replace(text, std::regex("[0-9]+\\.[0-9]+ ms"), "<t> ms");
      size_t at;
      while ((at = text.find(dir)) != std::string::npos) text.replace(at, dir.size(), "DIR");
      if (!text.empty() && text[0] == '{') text = nlohmann::json::parse(text).dump(1);
    } else if (e.path().extension() == ".json") {
      nlohmann::json j = nlohmann::json::parse(text);
      strip(j);
      text = j.dump(1);
    }
    files[rel] = text;
  }
  return files;
}

void ExpectSameTrees(const std::string& a, const std::string& b) {
  const auto ta = Tree(a), tb = Tree(b);
  ASSERT_FALSE(ta.empty());
  std::vector<std::string> na, nb;
  for (const auto& [k, v] : ta) na.push_back(k);
  for (const auto& [k, v] : tb) nb.push_back(k);
  ASSERT_EQ(na, nb);
  for (const auto& [k, v] : ta) EXPECT_EQ(v, tb.at(k)) << "differs: " << k;
}

// Four tasks, more than the threads: the pool's order of completion varies,
// the outputs must not (no shared mutable state in the code the tasks call).
std::string FourTasks() {
  return std::string(kSteady) + ContinueTask("branch_10", 10, 5, 8) +
         ContinueTask("branch_12", 12, 5, 8) + ContinueTask("branch_8", 8, 4, 7);
}

TEST(Run, OneAndTwoThreadsGiveIdenticalFiles) {
  const std::string dir = Fresh("jobs");
  WriteText(dir + "/study.toml", FourTasks());
  ASSERT_EQ(Vbif("run " + dir + "/study.toml --out " + dir + "/j1 --jobs 1").code, 0);
  const RunResult r2 = Vbif("run " + dir + "/study.toml --out " + dir + "/j2 --jobs 2");
  ASSERT_EQ(r2.code, 0) << r2.err;
  EXPECT_NE(r2.out.find("2 thread(s)"), std::string::npos) << r2.out;
  ExpectSameTrees(dir + "/j1", dir + "/j2");
  fs::remove_all(dir);
}

// mpirun -n 2: the tasks shared out round robin (task 0 and 2 on rank 0, 1 and
// 3 on rank 1), rank 0 writing study.json; the files are those of one process.
// The environment makes Open MPI 4 work in containers and as root: running as
// root needs OMPI_ALLOW_RUN_AS_ROOT(_CONFIRM); --oversubscribe allows two ranks
// on one core; binding is off (cpusets of containers); shared memory without
// the CMA single-copy mechanism (ptrace is often forbidden in containers).
// Compiled only when vbif is built with MPI (cmake/VbifMpi.cmake defines
// VBIF_MPIEXEC); scripts/setup.sh installs Open MPI, so CI always builds it.
#ifdef VBIF_MPIEXEC
TEST(Run, MpiTwoRanksGiveIdenticalFiles) {
  const std::string dir = Fresh("mpi");
  WriteText(dir + "/study.toml", FourTasks());
  ASSERT_EQ(Vbif("run " + dir + "/study.toml --out " + dir + "/single --jobs 1").code, 0);
  const std::string env =
      "env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 "
      "OMPI_MCA_btl_vader_single_copy_mechanism=none OMPI_MCA_btl=self,vader "
      "OMPI_MCA_rmaps_base_oversubscribe=1 OMPI_MCA_hwloc_base_binding_policy=none ";
  const RunResult r = Shell(env + VBIF_MPIEXEC + " -n 2 " + kVbif + " run " + dir +
                            "/study.toml --out " + dir + "/mpi --jobs 1");
  ASSERT_EQ(r.code, 0) << r.out << r.err;
  // Each rank ran its share (its progress lines on stderr): rank 1 the tasks
  // of index 1 and 3.
  EXPECT_NE(r.err.find("rank 0: task steady_a: ok"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("rank 1: task branch_10: ok"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("rank 1: task branch_8: ok"), std::string::npos) << r.err;
  EXPECT_NE(r.out.find("(2 rank(s)"), std::string::npos) << r.out;
  ExpectSameTrees(dir + "/single", dir + "/mpi");
  fs::remove_all(dir);
}
#endif  // VBIF_MPIEXEC

}  // namespace
