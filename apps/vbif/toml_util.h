// TOML helpers shared by the study files (vbif run) and the maneuver files
// (vbif maneuver): parsing with one-line errors and the names of node types.
#pragma once

#include <string>
#include <toml++/toml.h>

namespace vbif::cli {

// Parses `text` (the contents of the file `path`). A syntax error raises
// UsageError with one line "PATH:LINE: key 'KEY': TOML syntax error: ...",
// the key named when the offending line has the form KEY = ....
toml::table ParseTomlText(const std::string& text, const std::string& path);

// Reads and parses the file `path` (UsageError if it cannot be read).
toml::table ParseTomlFile(const std::string& path);

// "a table", "an array", "a string", "an integer", "a number", ... for messages.
std::string TomlTypeName(const toml::node& v);

}  // namespace vbif::cli
