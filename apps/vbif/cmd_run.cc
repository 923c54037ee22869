// vbif run: a batch study (study.h) on a pool of threads, and on MPI ranks
// when launched by mpirun; each task's run folder is produced in a temporary
// folder and renamed into OUT/<task> once it succeeded.
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "cli.h"
#include "study.h"

#ifdef VBIF_HAVE_MPI
// The C API only: without these mpi.h also declares the deprecated C++
// bindings, which live in another library (libmpi_cxx).
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace po = boost::program_options;
namespace fs = std::filesystem;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif run STUDY.toml --out DIR [--jobs N] [--force]\n"
    "       mpirun -n R vbif run STUDY.toml --out DIR [--jobs N] [--force]\n"
    "\n"
    "Runs the tasks of a study file (README, \"Batch studies\"): each [[task]] is\n"
    "one run of vbif continue, hopf-curve, fold-curve, orbits, phase-portrait,\n"
    "maneuver, steady or lqr, its keys the subcommand's flags (gamma_deg = 5 -> --gamma-deg 5). The whole file is\n"
    "checked first (one line FILE:LINE: key 'KEY': ..., exit 2, nothing written).\n"
    "Tasks run in file order on N threads; each writes DIR/<name>/ (the run\n"
    "folder, log.txt with its report, task.json with its spec) only once it\n"
    "succeeded. A task whose DIR/<name>/task.json holds the same spec is skipped\n"
    "unless --force. DIR/study.json lists every task with its status; the exit\n"
    "status is 1 if a task failed. Under mpirun the tasks are shared out round\n"
    "robin by index among the ranks, and rank 0 writes study.json.";

enum class Status { kOk, kFailed, kSkipped };

const char* ToString(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kFailed: return "failed";
    case Status::kSkipped: return "skipped";
  }
  return "?";
}

struct Outcome {
  Status status = Status::kFailed;
  std::string reason;
  double seconds = 0.0;
};

// --- MPI ---------------------------------------------------------------------

// mpirun (Open MPI's ORTE or PRRTE, or another PMIx/PMI launcher) sets these
// in every rank's environment; a plain `vbif run` never calls MPI_Init and so
// needs no MPI runtime.
bool LaunchedByMpirun() {
  return std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMIX_RANK") ||
         std::getenv("PMI_RANK");
}

class MpiSession {
 public:
  MpiSession() {
    if (!LaunchedByMpirun()) return;
#ifdef VBIF_HAVE_MPI
    // Only the main thread calls MPI; the worker threads never do.
    int provided = 0;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    active_ = true;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
#else
    const char* n = std::getenv("OMPI_COMM_WORLD_SIZE");
    if (n && std::atoi(n) > 1)
      throw UsageError("launched by mpirun, but this vbif was built without MPI (cmake/VbifMpi.cmake)");
#endif
  }
  ~MpiSession() {
#ifdef VBIF_HAVE_MPI
    if (active_) MPI_Finalize();
#endif
  }
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }

  // Rank 0's value on every rank.
  int Broadcast(int value) const {
#ifdef VBIF_HAVE_MPI
    if (active_) MPI_Bcast(&value, 1, MPI_INT, 0, MPI_COMM_WORLD);
#endif
    return value;
  }

  // Every rank's text, on rank 0 (in rank order); empty elsewhere.
  std::vector<std::string> Gather(const std::string& mine) const {
#ifdef VBIF_HAVE_MPI
    if (active_) {
      int n = int(mine.size());
      const size_t ranks = static_cast<size_t>(size_);
      std::vector<int> sizes(ranks), offsets(ranks);
      MPI_Gather(&n, 1, MPI_INT, sizes.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
      int total = 0;
      for (int r = 0; r < size_; ++r) {
        offsets[size_t(r)] = total;
        total += sizes[size_t(r)];
      }
      std::string all(size_t(rank_ == 0 ? total : 0), '\0');
      MPI_Gatherv(mine.data(), n, MPI_CHAR, all.data(), sizes.data(), offsets.data(), MPI_CHAR, 0,
                  MPI_COMM_WORLD);
      std::vector<std::string> parts;
      if (rank_ == 0)
        for (int r = 0; r < size_; ++r)
          parts.push_back(all.substr(size_t(offsets[size_t(r)]), size_t(sizes[size_t(r)])));
      return parts;
    }
#endif
    return {mine};
  }

 private:
  bool active_ = false;
  int rank_ = 0;
  int size_ = 1;
};

// --- progress ------------------------------------------------------------------

// Progress on stderr, so that stdout keeps the summary (CONVENTIONS, "Code
// shape"): on a terminal one status line redrawn in place, otherwise one line
// per finished task. A failure is always a line of its own.
class Progress {
 public:
  Progress(bool tty, int total, std::string prefix)
      : os_(std::cerr), tty_(tty), total_(total), prefix_(std::move(prefix)) {}

  void Started(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++started_;
    running_.push_back(name);
    if (tty_) Redraw();
  }

  void Finished(const std::string& name, const Outcome& o) {
    std::lock_guard<std::mutex> lock(mutex_);
    running_.erase(std::find(running_.begin(), running_.end(), name));
    if (o.status == Status::kFailed) ++failed_;
    else ++done_;
    if (tty_) os_ << "\r\033[K";
    if (o.status == Status::kFailed)
      os_ << "vbif run: " << prefix_ << "task " << name << " failed: " << o.reason << "\n";
    else if (!tty_ && o.status == Status::kOk)
      Print(os_, "%stask %s: ok in %.2f s\n", prefix_.c_str(), name.c_str(), o.seconds);
    else if (!tty_)
      Print(os_, "%stask %s: skipped (%s)\n", prefix_.c_str(), name.c_str(), o.reason.c_str());
    if (tty_) Redraw();
    os_ << std::flush;
  }

  void Close() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (tty_) os_ << "\r\033[K" << std::flush;
  }

 private:
  void Redraw() {
    std::string line = prefix_ + "[" + std::to_string(started_) + "/" + std::to_string(total_) +
                       "] done " + std::to_string(done_) + " running " +
                       std::to_string(running_.size()) + " failed " + std::to_string(failed_);
    if (!running_.empty()) {
      line += " \u2014";
      for (const auto& n : running_) line += " " + n;
    }
    winsize ws{};
    const size_t width = ioctl(STDERR_FILENO, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0 ? ws.ws_col : 80;
    // The dash is one column but three bytes.
    if (line.size() > width + 1) line = line.substr(0, width - 3) + "\u2026";
    os_ << "\r\033[K" << line << std::flush;
  }

  std::ostream& os_;
  const bool tty_;
  const int total_;
  const std::string prefix_;
  std::mutex mutex_;
  int started_ = 0, done_ = 0, failed_ = 0;
  std::vector<std::string> running_;
};

// --- one task ------------------------------------------------------------------

const Command* FindCommand(const std::string& name) {
  for (const auto& c : Commands())
    if (name == c.name) return &c;
  return nullptr;
}

std::string ReplaceAll(std::string s, const std::string& from, const std::string& to) {
  for (size_t at = s.find(from); !from.empty() && at != std::string::npos; at = s.find(from, at + to.size()))
    s.replace(at, from.size(), to);
  return s;
}

// DIR/<name>/task.json holds the same spec: the task is up to date.
bool UpToDate(const fs::path& dir, const nlohmann::json& spec) {
  std::ifstream in(dir / "task.json");
  if (!in) return false;
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  return j.is_object() && j.contains("spec") && j["spec"] == spec;
}

Outcome RunTask(const StudyTask& task, const std::string& out, bool force) {
  const auto t0 = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  const fs::path final_dir = fs::path(out) / task.name;
  Outcome o;
  if (!force && UpToDate(final_dir, task.spec)) {
    o.status = Status::kSkipped;
    o.reason = "up to date: task.json has the same spec";
    o.seconds = elapsed();
    return o;
  }
  // Tasks have distinct names and MPI ranks distinct tasks: these names are
  // the task's own.
  const fs::path tmp = fs::path(out) / ("." + task.name + ".tmp");
  const fs::path old = fs::path(out) / ("." + task.name + ".old");
  std::error_code ec;
  try {
    fs::remove_all(tmp);
    fs::remove_all(old);
    fs::create_directories(tmp);
    std::vector<std::string> args = task.args;
    if (task.writes_folder) {
      args.push_back("--out");
      args.push_back(tmp.string());
    }
    std::ostringstream report;
    int code = 1;
    try {
      code = FindCommand(task.kind)->run(args, report);
      if (code != 0) o.reason = "exit code " + std::to_string(code);
    } catch (const UsageError& e) {
      o.reason = std::string("bad input: ") + e.what();
    } catch (const std::invalid_argument& e) {
      o.reason = std::string("bad input: ") + e.what();
    } catch (const NumericalError& e) {
      o.reason = std::string("numerical failure: ") + e.what();
    } catch (const std::exception& e) {
      o.reason = std::string("error: ") + e.what();
    } catch (...) {
      o.reason = "unknown exception";
    }
    if (code != 0) {
      fs::remove_all(tmp, ec);
      o.seconds = elapsed();
      return o;
    }
    nlohmann::json record;
    record["spec"] = task.spec;
    std::vector<std::string> command = {"vbif", task.kind};
    command.insert(command.end(), task.args.begin(), task.args.end());
    // Without its --out (this folder), so that the record does not depend on
    // where the study's output folder is.
    record["command"] = command;
    WriteFileAtomic((tmp / "log.txt").string(),
                    ReplaceAll(report.str(), tmp.string(), final_dir.string()));
    WriteFileAtomic((tmp / "task.json").string(), record.dump(2) + "\n");
    // Into place: the previous folder aside, the new one in, the old removed.
    if (fs::exists(final_dir)) fs::rename(final_dir, old);
    fs::rename(tmp, final_dir);
    fs::remove_all(old, ec);
    o.status = Status::kOk;
  } catch (const std::exception& e) {
    fs::remove_all(tmp, ec);
    o.status = Status::kFailed;
    o.reason = std::string("cannot write the task's folder: ") + e.what();
  }
  o.seconds = elapsed();
  return o;
}

int DefaultJobs() {
  int hw = int(std::thread::hardware_concurrency());
  if (hw < 1) hw = 1;
  // Ranks on one node share its hardware threads.
  if (const char* local = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE")) {
    const int n = std::atoi(local);
    if (n > 1) hw = std::max(1, hw / n);
  }
  return hw;
}

int RunStudy(const std::vector<std::string>& args, std::ostream& os, const MpiSession& mpi) {
  po::options_description opts("options");
  std::string study_path, out;
  int jobs = 0;
  opts.add_options()
      ("study", po::value(&study_path)->required(), "the study file (also the first word)")
      ("out", po::value(&out)->required(), "output folder (created if missing)")
      ("jobs", po::value(&jobs)->default_value(0),
       "threads per process (0: the hardware threads, shared by the ranks on a node)")
      ("force", "re-run every task, also those up to date");
  po::positional_options_description pos;
  pos.add("study", 1);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm, &pos)) return 0;
  if (jobs < 0 || jobs > 1024) throw UsageError("--jobs: must be in 0..1024 (0: hardware threads)");
  const bool force = vm.count("force") > 0;
  const Study study = LoadStudy(study_path);

  // Rank 0 creates the folder; the others wait for its word.
  int made = 1;
  if (mpi.rank() == 0) {
    std::error_code ec;
    fs::create_directories(out, ec);
    made = fs::is_directory(out, ec) ? 1 : 0;
  }
  if (!mpi.Broadcast(made)) throw UsageError("--out: cannot create folder '" + out + "'");

  const auto t0 = std::chrono::steady_clock::now();
  std::vector<size_t> mine;
  for (size_t i = 0; i < study.tasks.size(); ++i)
    if (int(i % size_t(mpi.size())) == mpi.rank()) mine.push_back(i);
  if (jobs == 0) jobs = DefaultJobs();
  const int threads = std::max(1, std::min(jobs, int(mine.size())));

  const bool tty = ::isatty(STDERR_FILENO) && mpi.size() == 1;
  const std::string prefix = mpi.size() > 1 ? "rank " + std::to_string(mpi.rank()) + ": " : "";
  Progress progress(tty, int(mine.size()), prefix);
  std::vector<Outcome> outcomes(study.tasks.size());
  std::atomic<size_t> next{0};
  auto worker = [&] {
    for (size_t k = next++; k < mine.size(); k = next++) {
      const StudyTask& t = study.tasks[mine[k]];
      progress.Started(t.name);
      outcomes[mine[k]] = RunTask(t, out, force);
      progress.Finished(t.name, outcomes[mine[k]]);
    }
  };
  if (threads == 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    for (int j = 0; j < threads; ++j) pool.emplace_back(worker);
    for (auto& th : pool) th.join();
  }
  progress.Close();

  // Rank 0 collects the outcomes: [index, status, reason, seconds] each.
  nlohmann::json records = nlohmann::json::array();
  for (size_t i : mine)
    records.push_back({i, int(outcomes[i].status), outcomes[i].reason, outcomes[i].seconds});
  const std::vector<std::string> parts = mpi.Gather(records.dump());
  int code = 0;
  std::string error;
  if (mpi.rank() == 0) try {
    for (const auto& part : parts)
      for (const auto& r : nlohmann::json::parse(part)) {
        Outcome& o = outcomes[r[0].get<size_t>()];
        o.status = Status(r[1].get<int>());
        o.reason = r[2].get<std::string>();
        o.seconds = r[3].get<double>();
      }
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    int n_ok = 0, n_failed = 0, n_skipped = 0;
    nlohmann::json tasks = nlohmann::json::array();
    std::string failed_names;
    for (size_t i = 0; i < study.tasks.size(); ++i) {
      const Outcome& o = outcomes[i];
      n_ok += o.status == Status::kOk;
      n_skipped += o.status == Status::kSkipped;
      if (o.status == Status::kFailed) {
        ++n_failed;
        failed_names += " " + study.tasks[i].name;
      }
      tasks.push_back({{"name", study.tasks[i].name},
                       {"kind", study.tasks[i].kind},
                       {"status", ToString(o.status)},
                       {"reason", o.reason},
                       {"wall_time_s", o.seconds}});
    }
    nlohmann::json summary;
    summary["vbif_version"] = "0.1.0";
    summary["command"] = "run";
    summary["study"] = study.path;
    summary["tasks"] = tasks;
    summary["ok"] = n_ok;
    summary["skipped"] = n_skipped;
    summary["failed"] = n_failed;
    summary["wall_time_s"] = seconds;
    WriteFileAtomic((fs::path(out) / "study.json").string(), summary.dump(2) + "\n");
    Print(os, "%zu task(s): %d ok, %d skipped, %d failed%s in %.2f s (%d rank(s) x %d thread(s)) -> %s/study.json\n",
          study.tasks.size(), n_ok, n_skipped, n_failed,
          n_failed ? (" (" + failed_names.substr(1) + ")").c_str() : "", seconds, mpi.size(),
          threads, out.c_str());
    code = n_failed ? 1 : 0;
  } catch (const std::exception& e) {
    // Still reach the broadcast, which the other ranks wait in.
    error = e.what();
    code = 1;
  }
  code = mpi.Broadcast(code);
  if (!error.empty()) throw std::runtime_error(error);
  return code;
}

}  // namespace

int RunRun(const std::vector<std::string>& args, std::ostream& os) {
  const MpiSession mpi;
  try {
    return RunStudy(args, os, mpi);
  } catch (const std::exception&) {
    // The same bad input on every rank: rank 0 reports it (main.cc).
    if (mpi.rank() != 0) return 2;
    throw;
  }
}

}  // namespace vbif::cli
