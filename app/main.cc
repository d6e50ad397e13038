// charsim: the command-line front end. Thin: parses arguments and calls the libraries.
#include <CLI/CLI.hpp>
#include <iostream>

#include "app/commands.h"
#include "model/version.h"

int main(int argc, char** argv) {
  CLI::App app{"charsim: physics-driven character simulation (mocap and keyframes -> MuJoCo -> BVH)"};
  app.set_version_flag("--version", std::string("charsim ") + charsim::kVersion);
  app.require_subcommand(1);
  int exit_code = 0;
  charsim::app::AddModelCommands(app, &exit_code);
  charsim::app::AddSimCommands(app, &exit_code);
#ifdef CHARSIM_HAVE_VIEWER
  charsim::app::AddViewCommands(app, &exit_code);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  return exit_code;
}
