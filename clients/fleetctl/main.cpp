// fleetctl: generate and check worlds, plan missions offline, validate plans, write PDDL.
#include "commands.hpp"

#include <fleetd/json/error.hpp>

#include <iostream>

namespace fleetctl {

int report_input_error(const std::exception& e) {
  std::cerr << "error: " << e.what() << "\n";
  if (const auto* j = dynamic_cast<const fleetd::json::JsonError*>(&e)) {
    if (!j->field.empty()) std::cerr << "  path:    " << j->field << "\n";
    std::cerr << "  rule:    " << j->code << "\n";
    if (!j->element.empty()) std::cerr << "  element: " << j->element << "\n";
    if (j->line > 0) std::cerr << "  line:    " << j->line << " (byte " << j->byte_offset << ")\n";
  }
  return input_error;
}

}  // namespace fleetctl

int main(int argc, char** argv) {
  CLI::App app{
      "fleetctl: the fleetd command line.\n"
      "  world generate paper|intersection|charging|grid [grid options] [--out FILE]\n"
      "  world check FILE\n"
      "  plan --world W.json --missions M.json [--planner hierarchical|flat] [--json] [--seed N]\n"
      "  validate --world W.json --missions M.json --plan P.txt|P.json\n"
      "  pddl --world W.json --missions M.json --out DIR [--planner hierarchical|flat]\n"
      "Exit codes: 0 ok, 1 internal error, 2 input error (flags, files), 3 cannot plan (partial or failed),\n"
      "4 invalid plan. World and mission formats: docs/world-format.md, docs/mission-format.md.",
      "fleetctl"};
  app.require_subcommand(1);
  auto result = std::make_shared<fleetctl::Result>();
  fleetctl::add_world_commands(app, result);
#ifdef FLEETCTL_PLANNING
  fleetctl::add_plan_commands(app, result);
#else
  app.footer("This build has no planner: plan, validate and pddl are unavailable (see clients/CMakeLists.txt).");
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return fleetctl::input_error;
  } catch (const fleetd::json::JsonError& e) {
    return fleetctl::report_input_error(e);
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << "\n";
    return fleetctl::internal_error;
  }
  return result->code;
}
