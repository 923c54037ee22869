// Vehicle-parameter flags shared by the subcommands: --params FILE.toml and
// --param NAME=VALUE (repeatable, applied after the file).
#pragma once

#include <boost/program_options.hpp>

#include "vbif/vehicle/params.h"

namespace vbif::cli {

void AddModelOptions(boost::program_options::options_description* opts);

// Table 1 defaults, then the file, then each --param in order. Bad names or
// values raise UsageError naming them.
vehicle::VehicleParams ModelParamsFromOptions(const boost::program_options::variables_map& vm);

}  // namespace vbif::cli
