// Batch studies for `vbif run`: a TOML file of tasks, each one run of a
// subcommand (continue, hopf-curve, fold-curve, steady) whose keys are that
// subcommand's flags (gamma_deg = 5 -> --gamma-deg 5). LoadStudy parses and
// validates the whole file before anything runs (README, "Batch studies").
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli.h"

namespace vbif::cli {

struct StudyTask {
  std::string name;  // its folder under the study's output folder
  std::string kind;  // the subcommand
  int line = 0;      // the line of its [[task]] header
  // The subcommand's words (without --out), ready for Command::run.
  std::vector<std::string> args;
  // The subcommand has --out (writes a run folder); otherwise (steady) its
  // report is the task's output, log.txt.
  bool writes_folder = false;
  // The canonical spec, recorded in DIR/<name>/task.json: name, kind, every
  // flag with [defaults] merged in (TOML types kept), and the text of a
  // --params file (so that editing the file re-runs the task).
  nlohmann::json spec;
};

struct Study {
  std::string path;
  std::vector<StudyTask> tasks;
};

// Parses and validates `path`. Bad input raises UsageError with one line,
// "PATH:LINE: key 'KEY': what is wrong". Runs each task's subcommand in a dry
// run (README) but writes nothing. Not thread-safe (it captures std::cout
// while reading the subcommands' --help): call it before starting threads.
Study LoadStudy(const std::string& path);

// The kinds a task may have, in the order the README lists them, limited to
// the subcommands this build has.
std::vector<std::string> StudyKinds();

}  // namespace vbif::cli
