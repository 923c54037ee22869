#include "cli.h"

#include <cerrno>
#include <cstdarg>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <unistd.h>

namespace po = boost::program_options;

namespace vbif::cli {

double ParseFinite(const std::string& text, const std::string& what) {
  const char* s = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double x = std::strtod(s, &end);
  if (end == s || *end != '\0' || errno == ERANGE || !std::isfinite(x))
    throw UsageError(what + ": '" + text + "' is not a finite number");
  return x;
}

bool ParseOptions(const std::vector<std::string>& args, const po::options_description& opts,
                  const std::string& usage, po::variables_map* vm,
                  const po::positional_options_description* pos) {
  for (const auto& a : args) {
    if (a == "--help" || a == "-h") {
      std::cout << usage << "\n\n" << opts << "\n";
      return false;
    }
  }
  try {
    po::command_line_parser parser(args);
    parser.options(opts);
    if (pos) parser.positional(*pos);
    else parser.positional(po::positional_options_description());
    po::store(parser.run(), *vm);
    po::notify(*vm);
  } catch (const po::error& e) {
    throw UsageError(e.what());
  }
  return true;
}

void WriteFileAtomic(const std::string& path, const std::string& content) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  const fs::path dir = target.has_parent_path() ? target.parent_path() : fs::path(".");
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    throw UsageError("cannot write '" + path + "': folder '" + dir.string() + "' does not exist");
  std::string tmp_name = ".";
  tmp_name.append(target.filename().string()).append(".tmp.").append(std::to_string(::getpid()));
  const fs::path tmp = dir / tmp_name;
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw UsageError("cannot write '" + path + "'");
    out << content;
    out.flush();
    if (!out) {
      fs::remove(tmp, ec);
      throw UsageError("cannot write '" + path + "'");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw UsageError("cannot write '" + path + "': " + ec.message());
  }
}

std::string Num(double x) {
  if (!std::isfinite(x)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

std::vector<double> ParseList(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(ParseFinite(item, what));
  return out;
}

std::pair<double, double> ParseInterval(const std::string& text, const std::string& what) {
  const auto colon = text.find(':');
  if (colon == std::string::npos) throw UsageError(what + ": '" + text + "' is not LO:HI");
  const double lo = ParseFinite(text.substr(0, colon), what + " LO");
  const double hi = ParseFinite(text.substr(colon + 1), what + " HI");
  if (!(lo < hi)) throw UsageError(what + ": LO must be below HI, got '" + text + "'");
  return {lo, hi};
}

void MakeOutputFolder(const std::string& out) {
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (!std::filesystem::is_directory(out)) throw UsageError("--out: cannot create folder '" + out + "'");
}

void Print(std::ostream& os, const char* format, ...) {
  va_list args;
  va_start(args, format);
  va_list copy;
  va_copy(copy, args);
  const int n = std::vsnprintf(nullptr, 0, format, copy);
  va_end(copy);
  if (n > 0) {
    std::string text(size_t(n) + 1, '\0');
    std::vsnprintf(text.data(), text.size(), format, args);
    text.resize(size_t(n));
    os << text;
  }
  va_end(args);
}

}  // namespace vbif::cli
