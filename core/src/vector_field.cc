#include "vbif/core/vector_field.h"

namespace vbif {
namespace {
int IndexOf(const std::vector<VariableInfo>& vars, const std::string& name) {
  for (size_t i = 0; i < vars.size(); ++i)
    if (vars[i].name == name) return static_cast<int>(i);
  return -1;
}
}  // namespace

int VectorField::StateIndex(const std::string& name) const { return IndexOf(states_, name); }
int VectorField::ParamIndex(const std::string& name) const { return IndexOf(params_, name); }

}  // namespace vbif
