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
      "Against a running fleetd (--server URL, or $FLEETD_URL, default http://127.0.0.1:8080):\n"
      "  world export [--out F] | world import F\n"
      "  mission submit FILE | mission submit --type delivery --object water --target corridor2101 [--robot R]\n"
      "    (either with --watch: then follow them until done, as mission watch)\n"
      "  mission list [--status S --robot R --type T] | mission show ID | mission cancel ID | mission watch [ID...]\n"
      "  plan show [--pddl] [ID] | robots [ID] | block|unblock connection A B | block|unblock place P\n"
      "  replan | events [--kinds a,b] [--positions]\n"
      "Exit codes: 0 ok, 1 internal error (or fleetd answered 5xx), 2 input error (flags, files, or fleetd\n"
      "answered 4xx), 3 cannot plan (partial or failed; mission watch: some mission failed), 4 invalid plan,\n"
      "5 cannot reach fleetd, 6 timed out. Formats: docs/world-format.md, docs/mission-format.md; docs/fleetctl.md.",
      "fleetctl"};
  app.require_subcommand(1);
  app.fallthrough();  // --server may come after the subcommand
  auto result = std::make_shared<fleetctl::Result>();
  fleetctl::add_world_commands(app, result);
#ifdef FLEETCTL_PLANNING
  fleetctl::add_plan_commands(app, result);
#else
  app.footer("This build has no planner: plan, validate and pddl are unavailable (see clients/CMakeLists.txt).");
#endif
#ifdef FLEETCTL_SERVER
  fleetctl::add_server_commands(app, result);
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
