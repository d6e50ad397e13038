// The charsim subcommands, each a function of parsed options returning an exit code:
// 0 success, 1 failure (a run that could not finish), 2 bad input. Thin: the work is in the
// libraries.
#pragma once

#include <CLI/CLI.hpp>

namespace charsim::app {

// Registers the model/ commands: info, convert, positions, config.
void AddModelCommands(CLI::App& app, int* exit_code);
// Registers the sim/ and control/ commands: compile, track.
void AddSimCommands(CLI::App& app, int* exit_code);
// Registers the viewer/ commands: view, render.
void AddViewCommands(CLI::App& app, int* exit_code);

}  // namespace charsim::app
