#include <CLI/CLI.hpp>

int main(int argc, char** argv) {
  CLI::App app{"gwsim: guidewire simulation in patient-specific vessels"};
  app.require_subcommand(1);
  CLI11_PARSE(app, argc, argv);
  return 0;
}
