// Maneuver files for `vbif maneuver` and `vbif tune` (README, "Maneuvers"):
// a TOML description of a vehicle::ManeuverSpec, parsed and validated in
// full before anything runs, and the JSON of a maneuver's results.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli.h"
#include "vbif/vehicle/maneuver.h"
#include "vbif/vehicle/params.h"

namespace vbif::cli {

struct ManeuverFile {
  std::string path;
  std::string text;  // the file's contents (recorded in run.json)
  vehicle::ManeuverSpec spec;
  vehicle::VehicleParams params;  // Table 1, then `params = FILE`, then [param]
  std::vector<int> phase_lines;   // the line of each [[phase]] header
};

// Parses and validates `path`. Bad input raises UsageError with one line,
// "PATH:LINE: key 'KEY': what is wrong" (unknown keys, wrong types, missing
// fields, values out of range).
ManeuverFile LoadManeuverFile(const std::string& path);

// JSON of a phase's target and controller (as resolved) and of its summary:
// the objects of summary.json's "phases" array (README).
nlohmann::json PhaseJson(const vehicle::ManeuverPhase& phase, const vehicle::ResolvedPhase& r,
                         const vehicle::PhaseSummary& s);

}  // namespace vbif::cli
