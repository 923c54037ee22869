#include "model_options.h"

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "cli.h"

namespace po = boost::program_options;

namespace vbif::cli {

void AddModelOptions(po::options_description* opts) {
  opts->add_options()
      ("params", po::value<std::string>(), "vehicle parameter file (TOML, NAME = VALUE)")
      ("param", po::value<std::vector<std::string>>()->composing(),
       "override one parameter, NAME=VALUE (repeatable); names: m_v m_w J_G C D d q r "
       "k_x k_y a mu0 mu g");
}

vehicle::VehicleParams ModelParamsFromOptions(const po::variables_map& vm) {
  vehicle::VehicleParams vp;
  try {
    if (vm.count("params")) {
      const std::string path = vm["params"].as<std::string>();
      if (!std::filesystem::is_regular_file(path))
        throw UsageError("--params: cannot read '" + path + "'");
      vehicle::LoadParamsToml(&vp, path);
    }
    if (vm.count("param"))
      for (const auto& a : vm["param"].as<std::vector<std::string>>())
        vehicle::ApplyAssignment(&vp, a);
    vehicle::Validate(vp, /*need_wheel_inertia=*/false);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  return vp;
}

}  // namespace vbif::cli
