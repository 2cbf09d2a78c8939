#include "model/tools/progress.h"

#include <unistd.h>

#include <cstdio>
#include <utility>

namespace retarget {

Progress::Progress(std::string what, int total)
    : what_(std::move(what)),
      total_(total),
      shown_(total > 1 && isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()) {}

Progress::~Progress() { Clear(); }

void Progress::Clear() {
  if (!drew_) return;
  std::fprintf(stderr, "\r\033[K");
  std::fflush(stderr);
  drew_ = false;
}

void Progress::Start(const std::string& item) {
  if (!shown_) return;
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  char eta[32] = "";
  if (done_ > 0) {
    std::snprintf(eta, sizeof(eta), ", ETA %.0f s", elapsed / done_ * (total_ - done_));
  }
  // \033[K clears what a longer previous line left.
  std::fprintf(stderr, "\r\033[K%s: %d / %d done%s: %s", what_.c_str(), done_, total_, eta,
               item.c_str());
  std::fflush(stderr);
  drew_ = true;
  ++done_;
}

}  // namespace retarget
