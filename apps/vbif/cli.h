// Shared pieces of the vbif command-line program: error kinds mapped to exit
// codes, number parsing that rejects NaN and junk, atomic output files.
//
// Exit codes: 0 success; 2 bad input (one line on stderr naming the bad value);
// 1 numerical failure (its message on stderr).
#pragma once

#include <boost/program_options.hpp>
#include <map>
#include <ostream>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace vbif::cli {

// Bad input: exit 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// A numerical failure: exit 1.
struct NumericalError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// One subcommand: `args` are the words after the subcommand's name; its report
// goes to `os` (std::cout from main; a task's log in a batch study). Returns
// the exit code; throws UsageError / NumericalError.
struct Command {
  const char* name;
  const char* summary;
  int (*run)(const std::vector<std::string>& args, std::ostream& os);
};

// The registry of subcommands (defined in main.cc).
const std::vector<Command>& Commands();

// Parses `text` as a finite double; `what` names the flag in the message.
double ParseFinite(const std::string& text, const std::string& what);

// "a,b,c" -> numbers; `what` names the flag in messages.
std::vector<double> ParseList(const std::string& text, const std::string& what);

// "LO:HI" -> (LO, HI) with LO < HI; `what` names the flag in messages.
std::pair<double, double> ParseInterval(const std::string& text, const std::string& what);

// Creates the run folder `out` (--out) if missing; UsageError if that fails.
// Called after every other input is checked and before any work, so that a
// dry run with an impossible --out stops here (vbif run relies on this).
void MakeOutputFolder(const std::string& out);

// Parses the words with the options; --help prints `usage` and the options to
// stdout and returns false (the caller then exits 0). Boost errors (unknown
// flag, missing value, ...) become UsageError.
bool ParseOptions(const std::vector<std::string>& args,
                  const boost::program_options::options_description& opts,
                  const std::string& usage, boost::program_options::variables_map* vm,
                  const boost::program_options::positional_options_description* pos = nullptr);

// Writes `content` to `path` through a temporary file in the same folder and
// a rename, so that a failed run never leaves a half-written file. The folder
// must exist (a mistyped path is an error, not a new folder).
void WriteFileAtomic(const std::string& path, const std::string& content);

// printf-style formatting onto a stream.
void Print(std::ostream& os, const char* format, ...) __attribute__((format(printf, 2, 3)));

// Formats a double with 17 significant digits (round-trip), "null" if not finite.
std::string Num(double x);

}  // namespace vbif::cli
