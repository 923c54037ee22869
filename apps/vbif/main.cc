// vbif: continuation and bifurcation analysis of vehicle models.
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "cli.h"

namespace vbif::cli {
// Subcommands, each in its own cmd_*.cc.
int RunTire(const std::vector<std::string>& args, std::ostream& os);
int RunTireGrid(const std::vector<std::string>& args, std::ostream& os);
int RunSteady(const std::vector<std::string>& args, std::ostream& os);
int RunContinue(const std::vector<std::string>& args, std::ostream& os);
int RunHopfCurve(const std::vector<std::string>& args, std::ostream& os);
int RunFoldCurve(const std::vector<std::string>& args, std::ostream& os);
int RunRun(const std::vector<std::string>& args, std::ostream& os);
int RunOrbits(const std::vector<std::string>& args, std::ostream& os);
int RunSimulate(const std::vector<std::string>& args, std::ostream& os);
int RunPhasePortrait(const std::vector<std::string>& args, std::ostream& os);
int RunLqr(const std::vector<std::string>& args, std::ostream& os);
int RunManeuverCommand(const std::vector<std::string>& args, std::ostream& os);
int RunTune(const std::vector<std::string>& args, std::ostream& os);

const std::vector<Command>& Commands() {
  static const std::vector<Command> kCommands = {
      {"tire", "tire forces and aligning moment at given slips", RunTire},
      {"tire-grid", "tire forces on a grid of slips (CSV), for Figs 6, 7 and B3", RunTireGrid},
      {"steady", "every steady state in a box, with stability (MDBM, no initial guess)", RunSteady},
      {"continue", "branches of steady states while Md (or v) varies, with LP, BP, HB, NSM points",
       RunContinue},
      {"hopf-curve", "the Hopf curve in (Md, gamma) with generalized Hopf points (Fig 9a)",
       RunHopfCurve},
      {"fold-curve", "fold curves in (Md, gamma) with Bogdanov-Takens and cusp points",
       RunFoldCurve},
      {"lqr", "the LQR gain at a steady state (eqs 36-41), with A, B and closed-loop eigenvalues",
       RunLqr},
      {"maneuver", "a closed-loop maneuver from a TOML file: LQR/explicit controllers switched by time or event (Figs 14-16)",
       RunManeuverCommand},
      {"tune", "NLopt search of one maneuver phase's LQR weights (Q, R) for fast convergence",
       RunTune},
      {"simulate", "a trajectory with the latent x-y trace (CVODE), events, Poincare period",
       RunSimulate},
      {"phase-portrait", "trajectories from a grid in (arctan(sigma/v), omega), Fig 10",
       RunPhasePortrait},
      {"orbits", "periodic orbits from the Hopf points while Md varies, with PD, LPC, NS, NSM (Fig 9b-g)",
       RunOrbits},
      {"run", "a batch study: the tasks of a TOML file on threads (and MPI ranks)", RunRun},
  };
  return kCommands;
}
}  // namespace vbif::cli

namespace {
void PrintUsage(std::ostream& os) {
  os << "usage: vbif <command> [options]   (vbif <command> --help for its options)\n\n"
        "commands:\n";
  for (const auto& c : vbif::cli::Commands()) os << "  " << c.name << "\t" << c.summary << "\n";
}
}  // namespace

int main(int argc, char** argv) {
  using namespace vbif::cli;
  if (argc < 2) {
    PrintUsage(std::cerr);
    return 2;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    PrintUsage(std::cout);
    return 0;
  }
  const std::vector<std::string> args(argv + 2, argv + argc);
  for (const auto& c : Commands()) {
    if (name != c.name) continue;
    try {
      return c.run(args, std::cout);
    } catch (const UsageError& e) {
      std::cerr << "vbif " << name << ": " << e.what() << "\n";
      return 2;
    } catch (const std::invalid_argument& e) {
      std::cerr << "vbif " << name << ": " << e.what() << "\n";
      return 2;
    } catch (const NumericalError& e) {
      std::cerr << "vbif " << name << ": numerical failure: " << e.what() << "\n";
      return 1;
    } catch (const std::exception& e) {
      std::cerr << "vbif " << name << ": error: " << e.what() << "\n";
      return 1;
    }
  }
  std::cerr << "vbif: unknown command '" << name << "' (vbif --help lists the commands)\n";
  return 2;
}
