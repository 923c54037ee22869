#include "vbif/continuation/branch.h"

namespace vbif {

const char* ToString(PointType type) {
  switch (type) {
    case PointType::kRegular:
      return "RG";
    case PointType::kEndPoint:
      return "EP";
    case PointType::kFold:
      return "LP";
    case PointType::kBranchPoint:
      return "BP";
    case PointType::kHopf:
      return "HB";
    case PointType::kNonsmooth:
      return "NSM";
    case PointType::kSingular:
      return "SING";
    case PointType::kPeriodDoubling:
      return "PD";
    case PointType::kFoldOfCycles:
      return "LPC";
    case PointType::kNeimarkSacker:
      return "NS";
    case PointType::kGeneralizedHopf:
      return "GH";
    case PointType::kBogdanovTakens:
      return "BT";
    case PointType::kCusp:
      return "CP";
  }
  return "unknown";
}

const char* ToString(SpecialPointStatus status) {
  switch (status) {
    case SpecialPointStatus::kConverged:
      return "converged";
    case SpecialPointStatus::kGuess:
      return "guess";
  }
  return "unknown";
}

}  // namespace vbif
