// Running the vbif program from the CLI tests: a shell command's stdout,
// stderr and exit code, and the checks every subcommand's bad input shares.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

namespace vbif::testing_cli {

struct RunResult {
  int code = -1;
  std::string out, err;
};

// Runs `command` in a shell, capturing stdout, stderr and the exit code. The
// stderr file is per process and call: ctest runs the tests in parallel.
inline RunResult Shell(const std::string& command) {
  static int calls = 0;
  const std::string err_file = ::testing::TempDir() + "vbif_cli_stderr_" +
                               std::to_string(::getpid()) + "_" + std::to_string(++calls) + ".txt";
  RunResult r;
  FILE* p = popen((command + " 2>" + err_file).c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream e(err_file);
  std::stringstream ss;
  ss << e.rdbuf();
  r.err = ss.str();
  std::remove(err_file.c_str());
  return r;
}

// Runs build/bin/vbif with `args` (a shell-quoted string).
inline RunResult Vbif(const std::string& args) {
  return Shell(std::string(VBIF_BIN_DIR) + "/vbif " + args);
}

inline int Lines(const std::string& s) {
  int n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

// Bad input: exit 2 and exactly one line on stderr that names the bad value,
// nothing on stdout.
inline void ExpectBadInput(const std::string& args, const std::string& named) {
  const RunResult r = Vbif(args);
  EXPECT_EQ(r.code, 2) << args << "\nstderr: " << r.err;
  EXPECT_EQ(Lines(r.err), 1) << args << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find(named), std::string::npos) << args << "\nstderr: " << r.err;
  EXPECT_TRUE(r.out.empty()) << args << "\nstdout: " << r.out;
}

}  // namespace vbif::testing_cli
