// The `rcm` subcommands. Each lives in its own file and registers itself on
// the app with its options and callback; tools/rcm.cc calls them in turn.
#pragma once

namespace CLI {
class App;
}

namespace rcm {

// `rcm match IMG0 IMG1 ...` (tools/match_command.cc).
void AddMatchCommand(CLI::App& app);

// `rcm eval homography|pose ...` (tools/eval_command.cc).
void AddEvalCommand(CLI::App& app);

// `rcm pack PHOTO_DIR... --output PACK` / `--depth-pairs INDEX` (tools/pack_command.cc).
void AddPackCommand(CLI::App& app);

// `rcm train --photos PACK --output DIR ...` (tools/train_command.cc).
void AddTrainCommand(CLI::App& app);

}  // namespace rcm
