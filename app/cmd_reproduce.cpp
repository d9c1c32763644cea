// `gwsim reproduce`: the paper's experiments (section 2): Tables 2-3, Figs. 9-10, timings.
#include "commands.h"
#include "reproduce.h"

#include <gwsim/core/error.h>

#include <cstdio>
#include <memory>

namespace gwsim::app {

void add_reproduce_command(CLI::App& app, CommandSlot& slot) {
  struct Cli {
    ReproduceOptions options;
    std::string out;
    std::string data;
    bool no_render = false;
  };
  auto cli = std::make_shared<Cli>();
  auto* cmd = app.add_subcommand(
      "reproduce",
      "Run the paper's experiments (section 2): a wire of N segments pushed along a route into a branch for each "
      "(theta_max, l), relaxed with home springs; energy before/after (Tables 2-3), figure grids (Figs. 9-10) and "
      "timings of collision detection, cancellation and relaxation next to the paper's");
  cmd->add_option("--out", cli->out, "Output folder")->required();
  cmd->add_option("--cases", cli->options.cases, "Cases: generated, beamadapter, vmtk")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--theta-max-deg", cli->options.theta_max_deg, "Joint strengths theta_max to test (degrees)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--segment-length-mm", cli->options.segment_length_mm, "Segment lengths l to test (mm)")
      ->delimiter(',')
      ->capture_default_str();
  cmd->add_option("--segments", cli->options.segments, "Segments N of the wire")->capture_default_str();
  cmd->add_option("--wire-radius-mm", cli->options.wire_radius_mm, "Wire radius r (mm)")->capture_default_str();
  cmd->add_option("--data", cli->data,
                  "Shared data folder holding beamadapter/ and vmtk-aorta/ (default: $GWSIM_SHARED_DATA, else a "
                  "shared/data found beside the working folder or the program)");
  cmd->add_flag("--quick", cli->options.quick, "Fewer timing repetitions and smaller figures (for tests)");
  cmd->add_flag("--no-render", cli->no_render, "Do not write the figure PNGs");
  cmd->callback([&slot, cli] {
    slot.run = [&slot, cli] {
      ReproduceOptions options = cli->options;
      options.render = !cli->no_render;
      options.data_dir = cli->data.empty() ? default_shared_data_dir() : std::filesystem::path(cli->data);
      if (!cli->data.empty() && !std::filesystem::is_directory(options.data_dir))
        throw InvalidInputError("--data", "'" + cli->data + "' is not a folder");
      validate(options);  // before creating anything
      StagedOutput staged(cli->out);
      const auto summary = run_reproduce(options, staged, slot.progress);
      staged.commit();
      for (const auto& c : summary["cases"]) {
        const auto& f = c["findings"];
        const int stationary = f["bent_but_already_stationary"].get<int>();
        const std::string apart =
            stationary > 0 ? " (" + std::to_string(stationary) + " bent starts already stationary, left as they were)" : "";
        std::printf("reproduce: %s (%s): %zu configurations; energy after <= before everywhere: %s; strictly lower "
                    "where bent: %s%s; behaviour depends on theta_max and l: %s\n",
                    c["case"].get<std::string>().c_str(), c["table"].get<std::string>().c_str(), c["configs"].size(),
                    f["energy_after_le_before_everywhere"].get<bool>() ? "yes" : "NO",
                    f["energy_strictly_lower_where_bent"].get<bool>() ? "yes" : "NO", apart.c_str(),
                    f["behaviour_depends_on_theta_max_and_l"].get<bool>() ? "yes" : "NO");
      }
      for (const auto& s : summary["skipped"]) std::printf("reproduce: %s\n", s["reason"].get<std::string>().c_str());
      std::printf("reproduce: outputs in %s (table2.md, table3.md, timings.md, summary.json, fig*.png)\n",
                  cli->out.c_str());
      return 0;
    };
  });
}

}  // namespace gwsim::app
